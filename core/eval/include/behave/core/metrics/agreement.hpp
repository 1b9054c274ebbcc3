// Agreement with the paired real frames, evaluation.md §4.5: RMSE, Lin's concordance (CCC) and
// Pearson r, per channel, pooled exactly over files and as per-file mean ± std. Conventions in
// statistics.hpp.
// Thread safety: the free functions are pure and callable concurrently; an AgreementAccumulator
// is used by one thread at a time.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

// ---- §4.5 CCC, RMSE, Pearson ----------------------------------------------------------------------

// On two equally long samples (throws "…: lengths differ (a vs b)"). Population moments.
// CCC = 2·s_xy / (s_x² + s_y² + (μ_x − μ_y)²). Conventions for constant data: if both samples are
// the same constant, CCC = 1 (perfect agreement; the formula is 0/0); if one is constant, s_xy = 0
// and CCC = 0 exactly (the mean-pose condition). Pearson r is NaN when either sample is constant.
double rmse(const std::vector<double>& x, const std::vector<double>& y);
double ccc(const std::vector<double>& x, const std::vector<double>& y);
double pearson(const std::vector<double>& x, const std::vector<double>& y);

struct ChannelAgreement {
  ChannelValues rmse, ccc, pearson;  // raw units for rmse; NaN for every channel when n = 0
  std::size_t n = 0;                 // paired frames (both valid); the same for every channel
};
// Exact pooling: per-channel co-moments merged with Chan et al.'s parallel formulas, so pooling
// files gives the result of one concatenated file (up to rounding) and a constant stays exactly
// constant. add() pairs frame t of gen with frame t of real, cropped to the shorter length,
// keeping frames valid in both.
class AgreementAccumulator {
 public:
  void add(const Sequence& gen, const Sequence& real);
  void merge(const AgreementAccumulator& other);
  ChannelAgreement result() const;
  std::size_t n() const { return n_; }

 private:
  std::size_t n_ = 0;
  ChannelValues mean_g_{}, mean_r_{}, m2_g_{}, m2_r_{}, c_gr_{}, sse_{};
};
ChannelAgreement agreement(const Sequence& gen, const Sequence& real);

// Pooled over all pairs, plus the per-file mean ± population std of each per-file value (files
// with no paired frame, and NaN values such as a constant file's Pearson r, are left out of that
// channel's figure; files_used says how many remained).
struct AgreementOverFiles {
  ChannelAgreement pooled;
  ChannelValues ccc_mean, ccc_std, rmse_mean, rmse_std, pearson_mean, pearson_std;
  std::array<std::size_t, kNumOutputs> ccc_files, rmse_files, pearson_files;
  std::vector<ChannelAgreement> per_file;
};
struct SequencePair {
  const Sequence* gen;
  const Sequence* real;
};
AgreementOverFiles agreement_over_files(const std::vector<SequencePair>& pairs);

}  // namespace behave::core::metrics
