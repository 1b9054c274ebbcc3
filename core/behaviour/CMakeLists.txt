add_library(behave_behaviour STATIC src/channels.cpp)
add_library(behave::behaviour ALIAS behave_behaviour)
target_include_directories(behave_behaviour PUBLIC include)
target_link_libraries(behave_behaviour PUBLIC behave_defaults behave::features)
