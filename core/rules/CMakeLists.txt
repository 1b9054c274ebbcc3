add_library(behave_rules STATIC src/rules.cpp src/listener.cpp)
add_library(behave::rules ALIAS behave_rules)
target_include_directories(behave_rules PUBLIC include)
target_link_libraries(behave_rules PUBLIC behave_defaults behave::behaviour behave::stream PRIVATE behave::common behave::features)
