add_library(behave_common STATIC src/json_reader.cpp src/hash.cpp src/schema.cpp)
add_library(behave::common ALIAS behave_common)
target_include_directories(behave_common PUBLIC include)
target_link_libraries(behave_common PUBLIC behave_defaults nlohmann_json::nlohmann_json PRIVATE OpenSSL::Crypto)
