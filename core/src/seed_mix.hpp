// Derived seeds: splitmix64 of a (seed, index) pair, so that every window, epoch or stream
// gets a well-spread, reproducible seed of its own. Internal to core/.
#pragma once

#include <cstdint>

namespace behave::core {

inline std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t index) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + index + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace behave::core
