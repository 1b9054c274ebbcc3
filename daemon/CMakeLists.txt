# behaved: the daemon. It sees the model only through infer's pimpl'd Model (no LibTorch header
# here) and links neither core/train nor core/eval (tests/CMakeLists.txt checks its link line).
add_executable(behaved main.cpp pipeline.cpp sources.cpp outputs.cpp csv_recorder.cpp metrics.cpp stderr_capture.cpp data_paths.cpp)
# The installed data directory, the last place a relative model/web/sample path is looked for
# (data_paths.hpp: the one next to the executable comes first).
target_compile_definitions(behaved PRIVATE BEHAVE_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/behave")
target_include_directories(behaved PRIVATE .)
target_link_libraries(behaved PRIVATE behave::infer behave::rules behave::conversation behave::stream behave::formats behave::features behave::config behave::net behave_version
                                      CLI11::CLI11 spdlog::spdlog PkgConfig::PORTAUDIO PkgConfig::SYSTEMD Threads::Threads)
