add_library(behave_stream STATIC src/postprocess.cpp src/behaviour_source.cpp src/stream.cpp src/stream_schema.cpp)
add_library(behave::stream ALIAS behave_stream)
target_include_directories(behave_stream PUBLIC include)
target_link_libraries(behave_stream PUBLIC behave_defaults behave::behaviour behave::features behave::common)
