add_executable(bench_features bench_features.cpp)
target_link_libraries(bench_features PRIVATE behave::features benchmark::benchmark)
target_compile_definitions(bench_features PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# The conversation layer per frame (modes, the listener's rules, the style), one thread.
add_executable(bench_conversation bench_conversation.cpp)
target_link_libraries(bench_conversation PRIVATE behave::conversation behave::rules behave::features benchmark::benchmark)
target_compile_definitions(bench_conversation PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# One 120-frame window through the paper-size AED generator (model.md §2), one thread.
add_executable(bench_model bench_model.cpp)
target_link_libraries(bench_model PRIVATE behave::infer_torch benchmark::benchmark)

# behave generate's pipeline on 10 minutes of speech with the paper-size AED, one thread.
add_executable(bench_generate bench_generate.cpp)
target_link_libraries(bench_generate PRIVATE behave::infer_torch benchmark::benchmark)
target_compile_definitions(bench_generate PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")

# A driver of a running behaved: links the tests' WebSocket client (compiled once when the tests
# are built, else compiled in) and knows the sample speech.
function(behave_daemon_driver name)
  if(TARGET behave_ws_client)
    add_executable(${name} ${ARGN})
    target_link_libraries(${name} PRIVATE behave_ws_client)
  else()
    add_executable(${name} ${ARGN} ${CMAKE_SOURCE_DIR}/tests/net/ws_client.cpp)
  endif()
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/tests/net)
  target_link_libraries(${name} PRIVATE behave::features nlohmann_json::nlohmann_json Boost::boost Threads::Threads)
  target_compile_definitions(${name} PRIVATE
    BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")
endfunction()

# Load driver for a running behaved: N paced UDP ingest streams with a WebSocket subscriber
# each, on one event loop; latency, completeness, late and lost frames, drops, CPU and RSS
# (scripts/bench_daemon.sh and scripts/bench_scaling.sh run it).
behave_daemon_driver(load_streams load_streams.cpp)
target_link_libraries(load_streams PRIVATE behave::net)

# Speech onset -> mouth motion through a running behaved: silence then speech as paced UDP
# streams, AU26's rise at the subscriber (scripts/bench_onset.sh runs it).
behave_daemon_driver(onset_latency onset_latency.cpp)
target_link_libraries(onset_latency PRIVATE behave::net)

# Frame pacing at a WebSocket subscriber, a Greta ZeroMQ subscriber and a VMC receiver of a
# running behaved (scripts/bench_pacing.sh runs it).
behave_daemon_driver(pacing pacing.cpp)
target_link_libraries(pacing PRIVATE PkgConfig::ZMQ)

# Soak and churn for a running behaved (issue 14): hours of speech over /v1/ingest by parallel
# streams with every frame accounted for, then connect/disconnect churn; the daemon's RSS, fds and
# threads sampled to CSV and SVG (scripts/soak.sh runs it).
behave_daemon_driver(soak soak.cpp)

# The soak's smoke in the test suite (about 1.5 minutes: 2 h of audio at 16 streams, 10,000
# cycles; the whole campaign is scripts/soak.sh). Not under sanitizers: their shadow memory and
# quarantine make RSS meaningless and the run many times longer.
if(BEHAVE_BUILD_TESTS AND NOT BEHAVE_SANITIZE)
  add_test(NAME soak_smoke
           COMMAND env BUILD_DIR=${CMAKE_BINARY_DIR} NO_BUILD=1 OUT_DIR=${CMAKE_BINARY_DIR}/soak-smoke
                   bash ${CMAKE_SOURCE_DIR}/scripts/soak.sh --smoke)
  set_tests_properties(soak_smoke PROPERTIES LABELS "e2e" TIMEOUT 600 RUN_SERIAL TRUE)
endif()
