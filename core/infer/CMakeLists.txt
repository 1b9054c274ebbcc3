# LibTorch stays behind the public headers (model.hpp's pimpl): only these translation units and
# the internal headers (internal/: nets.hpp, bundle_io.hpp, for train/, eval/, tests and benches
# through behave::infer_torch) include it.
# The manifest (and selftest.json) reader needs no LibTorch: its own library, so that the fuzzer
# builds without LibTorch.
add_library(behave_manifest STATIC src/manifest.cpp)
add_library(behave::manifest ALIAS behave_manifest)
target_include_directories(behave_manifest PUBLIC include)
target_link_libraries(behave_manifest
  PUBLIC behave_defaults behave::behaviour behave::features nlohmann_json::nlohmann_json
  PRIVATE behave::common)

add_library(behave_infer STATIC src/nets.cpp src/model.cpp)
add_library(behave::infer ALIAS behave_infer)
target_include_directories(behave_infer PUBLIC include PRIVATE internal)
target_include_directories(behave_infer SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
target_link_libraries(behave_infer
  PUBLIC behave_defaults behave::manifest behave::behaviour behave::stream behave::features nlohmann_json::nlohmann_json
  PRIVATE behave::common ${TORCH_LIBRARIES})

# For code that builds or trains networks itself: the internal headers and LibTorch.
add_library(behave_infer_torch INTERFACE)
add_library(behave::infer_torch ALIAS behave_infer_torch)
target_include_directories(behave_infer_torch INTERFACE internal)
target_include_directories(behave_infer_torch SYSTEM INTERFACE ${TORCH_INCLUDE_DIRS})
target_link_libraries(behave_infer_torch INTERFACE behave::infer ${TORCH_LIBRARIES})
