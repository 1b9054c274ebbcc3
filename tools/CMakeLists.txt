add_executable(behave behave.cpp features_cmd.cpp)
target_link_libraries(behave PRIVATE behave::features behave::core behave::config behave_version CLI11::CLI11)
