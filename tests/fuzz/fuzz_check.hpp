// What every fuzz target shares: an invariant check that aborts (libFuzzer then saves the input
// as a crash; the replay driver reports the file), the same in both builds.
#pragma once

#include <cstdio>
#include <cstdlib>

#define FUZZ_CHECK(cond)                                                                       \
  do {                                                                                         \
    if (!(cond)) {                                                                             \
      std::fprintf(stderr, "%s:%d: invariant failed: %s\n", __FILE__, __LINE__, #cond);        \
      std::abort();                                                                            \
    }                                                                                          \
  } while (0)
