# Two link units: the corpus reader needs no LibTorch (its tests and tools stay light), the
# trainer does.
add_library(behave_corpus STATIC src/corpus.cpp)
add_library(behave::corpus ALIAS behave_corpus)
target_include_directories(behave_corpus PUBLIC include)
target_link_libraries(behave_corpus PUBLIC behave_defaults behave::behaviour PRIVATE behave::common behave::features)

add_library(behave_train STATIC src/train.cpp src/gan_step.cpp)
add_library(behave::train ALIAS behave_train)
target_include_directories(behave_train PUBLIC include PRIVATE src)
target_link_libraries(behave_train
  PUBLIC behave_defaults behave::corpus behave::infer behave::behaviour
  PRIVATE behave::infer_torch behave::common behave::features behave_version)
