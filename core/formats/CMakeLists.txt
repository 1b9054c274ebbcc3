add_library(behave_formats STATIC src/formats.cpp)
add_library(behave::formats ALIAS behave_formats)
target_include_directories(behave_formats PUBLIC include)
target_link_libraries(behave_formats PUBLIC behave_defaults behave::behaviour)
