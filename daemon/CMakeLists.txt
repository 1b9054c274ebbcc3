# behaved: the daemon. Only main.cpp and the pipeline see the model through core's pimpl'd
# Model (no LibTorch header here).
add_executable(behaved main.cpp pipeline.cpp sources.cpp outputs.cpp metrics.cpp)
target_include_directories(behaved PRIVATE .)
target_link_libraries(behaved PRIVATE behave::core_nn behave::core behave::features behave::config behave::net behave_version
                                      CLI11::CLI11 spdlog::spdlog PkgConfig::PORTAUDIO PkgConfig::SYSTEMD Threads::Threads)
