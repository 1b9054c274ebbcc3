// The project's one random number generator: xoshiro256** 1.0 (Blackman & Vigna 2018) seeded
// through splitmix64 (Steele, Lea & Flood 2014), with uniform, bounded-integer, normal
// (Box–Muller) and shuffle draws written here. Unlike the std:: distributions, whose output is
// implementation defined, every draw is the same on every standard library and machine (given
// IEEE double arithmetic and the same libm for log/sin/cos/exp), so a seed means the same thing
// everywhere: training shuffles, CGAN noise, the rules teacher, the evaluation's subsamples.
// LibTorch's own generator (torch::manual_seed) drives only Dropout masks and weight
// initialisation, which LibTorch defines.
//
// Derived seeds: mix_seed(seed, index) gives every window, epoch, stream or rule its own
// well-spread seed.
// Thread safety: an Rng is one owner's state; the free functions are pure.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <utility>

namespace behave::core {

// One splitmix64 step: advances `state` by the golden gamma and returns the mixed value
// (seeded with 0, the first output is 0xE220A8397B1DCDAF, as Vigna's splitmix64.c).
inline std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// A seed derived from (seed, index): the splitmix64 finaliser of seed·φ + index + a constant.
inline std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t index) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + index + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

class Rng {
 public:
  // The four state words are the first four splitmix64 outputs from `seed`.
  explicit Rng(std::uint64_t seed) {
    std::uint64_t z = seed;
    for (auto& s : s_) s = splitmix64(z);
  }

  // xoshiro256** 1.0.
  std::uint64_t next() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  // In (0, 1): the top 53 bits, offset by half a step, so log(uniform()) is always finite.
  double uniform() { return (static_cast<double>(next() >> 11) + 0.5) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  bool chance(double p) { return uniform() < p; }
  // In [0, n), unbiased (rejection of the 2^64 mod n lowest values). Throws for n = 0.
  std::uint64_t below(std::uint64_t n) {
    if (n == 0) throw std::invalid_argument("Rng::below: n is 0");
    const std::uint64_t reject_below = (0 - n) % n;  // 2^64 mod n
    std::uint64_t r = next();
    while (r < reject_below) r = next();
    return r % n;
  }
  // Standard normal, Box–Muller; both values of a pair are used.
  double normal() {
    if (have_spare_) {
      have_spare_ = false;
      return spare_;
    }
    const double r = std::sqrt(-2.0 * std::log(uniform()));
    const double a = 2.0 * kPi * uniform();
    spare_ = r * std::sin(a);
    have_spare_ = true;
    return r * std::cos(a);
  }
  double lognormal(double median, double sigma) { return median * std::exp(sigma * normal()); }
  // Fisher–Yates, from the back: element i swaps with one of [0, i].
  template <class RandomIt>
  void shuffle(RandomIt first, RandomIt last) {
    const auto n = static_cast<std::uint64_t>(last - first);
    for (std::uint64_t i = n; i > 1; --i) {
      using std::swap;
      swap(first[static_cast<std::ptrdiff_t>(i - 1)], first[static_cast<std::ptrdiff_t>(below(i))]);
    }
  }

 private:
  static constexpr double kPi = 3.14159265358979323846;
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4];
  double spare_ = 0.0;
  bool have_spare_ = false;
};

}  // namespace behave::core
