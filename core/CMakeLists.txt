add_library(behave_core STATIC src/channels.cpp)
add_library(behave::core ALIAS behave_core)
target_include_directories(behave_core PUBLIC include PRIVATE src)
target_link_libraries(behave_core PUBLIC behave_defaults behave::features)
