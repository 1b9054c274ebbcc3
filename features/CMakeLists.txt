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
# sqrt and friends may be vectorised: errno is never read here, and results do not change
# (no -ffast-math: the descriptors depend on float32 summation order, features.md §2).
target_compile_options(behave_features PRIVATE -fno-math-errno)
target_link_libraries(behave_features
  PUBLIC behave_defaults
  PRIVATE PkgConfig::SNDFILE PkgConfig::SOXR)
if(BEHAVE_FFT STREQUAL "fftw")
  target_link_libraries(behave_features PRIVATE PkgConfig::FFTW3F)
  target_compile_definitions(behave_features PRIVATE BEHAVE_FFT_FFTW=1)
else()
  target_link_libraries(behave_features PRIVATE PkgConfig::KISSFFT)
endif()
