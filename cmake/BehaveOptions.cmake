# Per-target warning and sanitizer flags (pattern 14: flags on targets, not add_definitions).
find_program(BEHAVE_CCACHE ccache)
if(BEHAVE_CCACHE)
  set(CMAKE_C_COMPILER_LAUNCHER ${BEHAVE_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${BEHAVE_CCACHE})
endif()

add_library(behave_warnings INTERFACE)
target_compile_options(behave_warnings INTERFACE -Wall -Wextra -Wshadow -Wpedantic -Wnon-virtual-dtor)

add_library(behave_sanitize INTERFACE)
if(BEHAVE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "BEHAVE_FUZZ needs clang (libFuzzer); use the fuzz preset")
  endif()
  # Coverage instrumentation for every library the fuzz targets link; the targets add -fsanitize=fuzzer.
  if(BEHAVE_SANITIZE)
    set(BEHAVE_SANITIZE "${BEHAVE_SANITIZE},fuzzer-no-link")
  else()
    set(BEHAVE_SANITIZE "fuzzer-no-link")
  endif()
endif()
if(BEHAVE_SANITIZE)
  target_compile_options(behave_sanitize INTERFACE -fsanitize=${BEHAVE_SANITIZE} -fno-omit-frame-pointer
                                                   -fno-sanitize-recover=all)
  target_link_options(behave_sanitize INTERFACE -fsanitize=${BEHAVE_SANITIZE})
endif()

# behave_defaults: what every project target links.
add_library(behave_defaults INTERFACE)
target_link_libraries(behave_defaults INTERFACE behave_warnings behave_sanitize)
