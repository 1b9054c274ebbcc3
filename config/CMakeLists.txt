add_library(behave_config STATIC src/daemon_config.cpp)
add_library(behave::config ALIAS behave_config)
target_include_directories(behave_config PUBLIC include PRIVATE src)
target_link_libraries(behave_config PUBLIC behave_defaults behave::common behave::stream behave::conversation behave::net nlohmann_json::nlohmann_json)
