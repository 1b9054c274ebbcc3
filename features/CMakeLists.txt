add_library(behave_features STATIC
  src/dsp.cpp
  src/spectral20.cpp
  src/pitch.cpp
  src/voice.cpp
  src/extractor.cpp
  src/audio.cpp
  src/csv.cpp
)
add_library(behave::features ALIAS behave_features)
target_include_directories(behave_features PUBLIC include PRIVATE src)
target_link_libraries(behave_features
  PUBLIC behave_defaults
  PRIVATE PkgConfig::SNDFILE PkgConfig::SOXR PkgConfig::KISSFFT Eigen3::Eigen)
