add_executable(bench_features bench_features.cpp)
target_link_libraries(bench_features PRIVATE behave::features benchmark::benchmark)
target_compile_definitions(bench_features PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# One 120-frame window through the paper-size AED generator (model.md §2), one thread.
add_executable(bench_model bench_model.cpp)
target_link_libraries(bench_model PRIVATE behave::infer_torch benchmark::benchmark)

# behave generate's pipeline on 10 minutes of speech with the paper-size AED, one thread.
add_executable(bench_generate bench_generate.cpp)
target_link_libraries(bench_generate PRIVATE behave::infer_torch benchmark::benchmark)
target_compile_definitions(bench_generate PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# Load driver for a running behaved: N paced UDP ingest streams with a WebSocket subscriber
# each; latency, completeness, drops and RSS (scripts/bench_daemon.sh runs it).
if(TARGET behave_ws_client)  # the tests' client library, compiled once
  add_executable(load_streams load_streams.cpp)
  target_link_libraries(load_streams PRIVATE behave_ws_client)
else()
  add_executable(load_streams load_streams.cpp ${CMAKE_SOURCE_DIR}/tests/net/ws_client.cpp)
endif()
target_include_directories(load_streams PRIVATE ${CMAKE_SOURCE_DIR}/tests/net)
target_link_libraries(load_streams PRIVATE behave::net behave::features nlohmann_json::nlohmann_json Boost::boost Threads::Threads)
target_compile_definitions(load_streams PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# Frame pacing at a WebSocket subscriber, a Greta ZeroMQ subscriber and a VMC receiver of a
# running behaved (scripts/bench_pacing.sh runs it).
add_executable(pacing pacing.cpp)
target_link_libraries(pacing PRIVATE behave_ws_client behave::features nlohmann_json::nlohmann_json PkgConfig::ZMQ Threads::Threads)
target_include_directories(pacing PRIVATE ${CMAKE_SOURCE_DIR}/tests/net)
target_compile_definitions(pacing PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# Soak and churn for a running behaved (issue 14): hours of speech over /v1/ingest by parallel
# streams with every frame accounted for, then connect/disconnect churn; the daemon's RSS, fds and
# threads sampled to CSV and SVG (scripts/soak.sh runs it).
if(TARGET behave_ws_client)
  add_executable(soak soak.cpp)
  target_link_libraries(soak PRIVATE behave_ws_client)
else()
  add_executable(soak soak.cpp ${CMAKE_SOURCE_DIR}/tests/net/ws_client.cpp)
endif()
target_include_directories(soak PRIVATE ${CMAKE_SOURCE_DIR}/tests/net)
target_link_libraries(soak PRIVATE behave::features nlohmann_json::nlohmann_json Boost::boost Threads::Threads)
target_compile_definitions(soak PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")
