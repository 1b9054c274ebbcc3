// The 30 fps grid and the causal regression deltas (features.md §5, §6), as small public
// pieces so that they can be tested and reused on their own.
// Thread safety: CausalDelta is one stream's state; the functions are pure.
#pragma once

#include <array>
#include <cstdint>

namespace behave::features {

// 100 Hz row n feeds 30 fps frame i iff 3n < 10i + 10 and 3n + 6 > 10i (units of 1/300 s):
// frame 0 averages rows 0–3, every later frame 5 rows.
constexpr std::uint64_t first_row_of_frame(std::uint64_t i) { return i == 0 ? 0 : (10 * i - 6) / 3 + 1; }
constexpr std::uint64_t last_row_of_frame(std::uint64_t i) { return (10 * i + 9) / 3; }

// Causal W = 2 regression delta of N parallel series: Δ_t = [(x_{t−1} − x_{t−3}) +
// 2·(x_t − x_{t−4})] / 10, with x_{−k} = x_0 at the start. push() takes x_t, returns Δ_t.
template <int N>
class CausalDelta {
 public:
  using Vec = std::array<double, N>;
  Vec push(const Vec& x) {
    hist_[t_ % 5] = x;
    Vec d{};
    for (int c = 0; c < N; ++c)
      d[c] = ((at(t_ - 1)[c] - at(t_ - 3)[c]) + 2.0 * (x[c] - at(t_ - 4)[c])) / 10.0;
    ++t_;
    return d;
  }

 private:
  const Vec& at(std::int64_t t) const { return hist_[static_cast<std::size_t>((t < 0 ? 0 : t) % 5)]; }
  std::array<Vec, 5> hist_{};
  std::int64_t t_ = 0;
};

}  // namespace behave::features
