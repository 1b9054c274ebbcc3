add_executable(bench_features bench_features.cpp)
target_link_libraries(bench_features PRIVATE behave::features benchmark::benchmark)
target_compile_definitions(bench_features PRIVATE
  BEHAVE_SAMPLE_WAV="${CMAKE_SOURCE_DIR}/models/samples/libri_sense_and_sensibility.wav")
