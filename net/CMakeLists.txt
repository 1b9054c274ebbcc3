add_library(behave_net STATIC src/udp_audio.cpp)
add_library(behave::net ALIAS behave_net)
target_include_directories(behave_net PUBLIC include PRIVATE src)
target_link_libraries(behave_net PUBLIC behave_defaults behave::core)
