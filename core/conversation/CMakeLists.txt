add_library(behave_conversation STATIC src/conversation.cpp src/style.cpp)
add_library(behave::conversation ALIAS behave_conversation)
target_include_directories(behave_conversation PUBLIC include)
target_link_libraries(behave_conversation PUBLIC behave_defaults behave::behaviour behave::stream behave::rules nlohmann_json::nlohmann_json
                      PRIVATE behave::common)
