# behave_core: frames and channels, the manifest, the corpus reader (no LibTorch).
add_library(behave_core STATIC src/channels.cpp src/manifest.cpp src/corpus.cpp src/postprocess.cpp src/formats.cpp src/metrics.cpp src/rules.cpp)
add_library(behave::core ALIAS behave_core)
target_include_directories(behave_core PUBLIC include PRIVATE src)
target_link_libraries(behave_core
  PUBLIC behave_defaults behave::features nlohmann_json::nlohmann_json
  PRIVATE OpenSSL::Crypto PkgConfig::SNDFILE)

# behave_core_nn: the networks, bundles' weights, inference and training (LibTorch, behind
# the public headers: only these translation units include torch).
add_library(behave_core_nn STATIC src/nets.cpp src/model.cpp src/gan_step.cpp src/train.cpp src/generate.cpp src/fgd.cpp src/stream_generator.cpp)
add_library(behave::core_nn ALIAS behave_core_nn)
target_include_directories(behave_core_nn PUBLIC include PRIVATE src)
target_include_directories(behave_core_nn SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
target_link_libraries(behave_core_nn PUBLIC behave_core PRIVATE ${TORCH_LIBRARIES} behave_version)
