// The streaming front end: framing, the two branches, F0 decision, smoothing, row assembly,
// 30 fps averaging and causal deltas (features.md §3–§7).
#include "behave/features/extractor.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <deque>
#include <stdexcept>
#include <string>

#include "behave/features/frame_grid.hpp"
#include "dsp.hpp"
#include "pitch.hpp"
#include "spectral20.hpp"
#include "voice.hpp"

namespace behave::features {

const char* fft_library() { return dsp::fft_backend(); }

const std::array<std::string, kNumLld>& lld_names() {
  static const std::array<std::string, kNumLld> names = {
      "Loudness_sma3",         "F0semitoneFrom27.5Hz_sma3nz", "shimmerLocaldB_sma3nz",
      "logRelF0-H1-H2_sma3nz", "logRelF0-H1-A3_sma3nz",       "mfcc1_sma3",
      "mfcc2_sma3",            "mfcc3_sma3",                  "mfcc4_sma3"};
  return names;
}

const std::array<std::string, kNumFeatures>& feature_names() {
  static const std::array<std::string, kNumFeatures> names = [] {
    std::array<std::string, kNumFeatures> n;
    for (int i = 0; i < kNumLld; ++i) {
      n[i] = lld_names()[i];
      n[kNumLld + i] = lld_names()[i] + "_de";
      n[2 * kNumLld + i] = lld_names()[i] + "_de_de";
    }
    return n;
  }();
  return names;
}

namespace {

// Index of each descriptor in a row (the base order of features.md §6).
enum : int { kLoud = 0, kF0 = 1, kShimmer = 2, kH1H2 = 3, kH1A3 = 4, kMfcc1 = 5 };

constexpr float kEnergyGate = 0.001f;  // features.md §4.1 step 4: voiced only if E > 0.001

// features.md §4.1 step 5.
float semitones(float f0_hz) {
  if (f0_hz <= 0.0f) return 0.0f;
  if (f0_hz <= 29.136f) return 1.0f;
  return static_cast<float>(12.0 * std::log2(static_cast<double>(f0_hz) / 27.5));
}

// sma3nz (features.md §4.7): 0 stays 0; otherwise the mean of the non-zero neighbours.
float sma3nz(float prev, float cur, float next) {
  if (cur == 0.0f) return 0.0f;
  float sum = cur;
  int n = 1;
  if (prev != 0.0f) { sum += prev; ++n; }
  if (next != 0.0f) { sum += next; ++n; }
  return sum / static_cast<float>(n);
}

float sma3(float prev, float cur, float next) { return (prev + cur + next) / 3.0f; }

}  // namespace

std::array<float, kNumFeatures> silence_features() {
  static const std::array<float, kNumFeatures> silence = [] {
    std::vector<float> zeros(kSampleRateHz / 2, 0.0f);
    const Features f = extract(zeros);
    std::array<float, kNumFeatures> v{};
    // Base descriptors of digital silence; the deltas of a constant are 0.
    for (int c = 0; c < kNumLld; ++c) v[c] = f.frames.at(2).v[c];
    return v;
  }();
  return silence;
}

struct Extractor::Impl {
  explicit Impl(ExtractorOptions o)
      : opt(o),
        a20(dsp::kLen20, dsp::kFft20, dsp::hamming320()),
        a60(dsp::kLen60, dsp::kFft60, dsp::gauss960()),
        viterbi(o.viterbi_buffer_frames) {}

  ExtractorOptions opt;
  dsp::BranchAnalyser a20, a60;
  dsp::Spectrum s20, s60;
  detail::MelFeatures mel;
  detail::FormantF3 formant;
  detail::ShsPitch shs;
  detail::PitchViterbi viterbi;
  detail::ShimmerReader shimmer;

  // Audio history: samples [buf_begin, buf_begin + buf.size()) of the stream.
  std::vector<float> buf;
  std::int64_t buf_begin = 0;
  std::uint64_t total = 0;
  bool finished = false;

  std::int64_t next20 = 0;  // next 20 ms frame to analyse
  std::int64_t next60 = 0;  // next 60 ms frame to analyse

  struct Raw20 {
    float loudness;
    std::array<float, 4> mfcc;
    // The low bins of the complex spectrum, kept until the F0 decision: F3 is computed only
    // for voiced frames, the only ones whose H1-A3 uses it (features.md §4.6).
    std::array<std::complex<float>, detail::FormantF3::kResynthBins> low_bins;
  };
  std::deque<Raw20> raw20;  // 20 ms frames raw20_begin, …
  std::int64_t raw20_begin = 0;

  struct Pending60 {
    std::vector<float> mag;
    float energy;
  };
  std::deque<Pending60> pending60;  // analysed 60 ms frames awaiting the F0 decision
  std::vector<std::vector<float>> mag_pool;

  std::deque<std::array<float, 4>> raw60;  // decided: ST, shimmer, H1-H2, H1-A3
  std::int64_t raw60_begin = 0;
  std::int64_t decided = 0;  // 60 ms frames decided so far

  std::uint64_t rows = 0;
  std::deque<LldRow> row_hist;  // rows still needed for the 30 fps average
  std::vector<LldRow> lld_out;

  std::uint64_t frames = 0;
  std::vector<FeatureFrame> frame_out;
  CausalDelta<kNumLld> delta, delta2;  // Δ of the base series, and Δ of Δ (features.md §6)

  void accept(const float* x, std::size_t n);
  void analyse();
  void drain_viterbi();
  void emit_rows();
  void emit_frames();
  void trim();
};

void Extractor::Impl::accept(const float* x, std::size_t n) {
  if (finished) throw std::logic_error("Extractor::accept after finish");
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]))
      throw std::invalid_argument("non-finite sample at index " + std::to_string(total + i));
  }
  buf.insert(buf.end(), x, x + n);
  total += n;
  analyse();
}

void Extractor::Impl::analyse() {
  const auto have = static_cast<std::int64_t>(total);
  while (next20 * dsp::kHopSamples + dsp::kLen20 <= have) {
    const float* x = buf.data() + (next20 * dsp::kHopSamples - buf_begin);
    a20.analyse(x, s20);
    Raw20 r{};
    mel.compute(s20.mag.data(), r.loudness, r.mfcc);
    std::copy_n(s20.X.begin(), r.low_bins.size(), r.low_bins.begin());
    raw20.push_back(r);
    ++next20;
  }
  while (next60 * dsp::kHopSamples + dsp::kLen60 <= have) {
    const float* x = buf.data() + (next60 * dsp::kHopSamples - buf_begin);
    a60.analyse(x, s60);
    Pending60 p;
    if (!mag_pool.empty()) {
      p.mag = std::move(mag_pool.back());
      mag_pool.pop_back();
    }
    p.mag.assign(s60.mag.begin(), s60.mag.end());
    p.energy = a60.windowed_rms();
    viterbi.push(shs(p.mag.data()));
    pending60.push_back(std::move(p));
    ++next60;
    drain_viterbi();
  }
  trim();
}

void Extractor::Impl::drain_viterbi() {
  float f0 = 0.0f;
  while (viterbi.pop(f0)) {
    const std::int64_t m = decided;
    Pending60& p = pending60.front();
    const float f0_gated = p.energy > kEnergyGate ? f0 : 0.0f;
    const float shim = shimmer.process(m, f0_gated, buf.data(), buf_begin,
                                       static_cast<std::int64_t>(buf.size()));
    const float f3 =
        f0_gated > 0.0f ? formant(raw20.at(static_cast<std::size_t>(m - raw20_begin)).low_bins.data()) : 0.0f;
    const detail::HarmonicLevels h = detail::harmonics(f0_gated, p.mag.data(), f3);
    raw60.push_back({semitones(f0_gated), shim, h.h1h2, h.h1a3});
    mag_pool.push_back(std::move(p.mag));
    pending60.pop_front();
    ++decided;
  }
  emit_rows();
}

void Extractor::Impl::emit_rows() {
  // Row m needs the decided 60 ms frame m + 1 for sma3nz (edge-replicated at the end).
  while (static_cast<std::int64_t>(rows) + 1 < decided ||
         (finished && static_cast<std::int64_t>(rows) < decided)) {
    const auto m = static_cast<std::int64_t>(rows);
    auto at60 = [&](std::int64_t k) -> const std::array<float, 4>& {
      k = std::clamp<std::int64_t>(k, 0, decided - 1);  // edge replication (§4.7)
      return raw60[static_cast<std::size_t>(k - raw60_begin)];
    };
    auto at20 = [&](std::int64_t k) -> const Raw20& {
      k = std::clamp<std::int64_t>(k, 0, next20 - 1);
      return raw20[static_cast<std::size_t>(k - raw20_begin)];
    };
    LldRow row;
    row.index = rows;
    const Raw20 &p20 = at20(m - 1), &c20 = at20(m), &n20 = at20(m + 1);
    row.v[kLoud] = sma3(p20.loudness, c20.loudness, n20.loudness);
    for (int c = 0; c < 4; ++c) row.v[kMfcc1 + c] = sma3(p20.mfcc[c], c20.mfcc[c], n20.mfcc[c]);
    const auto &p60 = at60(m - 1), &c60 = at60(m), &n60 = at60(m + 1);
    for (int c = 0; c < 4; ++c) row.v[kF0 + c] = sma3nz(p60[c], c60[c], n60[c]);
    ++rows;
    if (opt.keep_lld) lld_out.push_back(row);
    row_hist.push_back(row);
    emit_frames();
  }
  // Keep the raw values that the next row's smoothing reads (m − 1 onwards).
  const std::int64_t keep = std::max<std::int64_t>(0, static_cast<std::int64_t>(rows) - 1);
  while (raw60_begin < keep && !raw60.empty()) {
    raw60.pop_front();
    ++raw60_begin;
  }
  // 20 ms values are also needed by the pending F0 decisions (F3 of frame `decided`).
  const std::int64_t keep20 = std::min<std::int64_t>(keep, decided);
  while (raw20_begin < keep20 && !raw20.empty()) {
    raw20.pop_front();
    ++raw20_begin;
  }
}

void Extractor::Impl::emit_frames() {
  while (rows > last_row_of_frame(frames)) {
    const std::uint64_t i = frames;
    const std::uint64_t first = first_row_of_frame(i), last = last_row_of_frame(i);
    std::array<double, kNumLld> x{};
    for (const LldRow& r : row_hist) {
      if (r.index < first || r.index > last) continue;
      for (int c = 0; c < kNumLld; ++c) x[c] += r.v[c];
    }
    const double count = static_cast<double>(last - first + 1);
    for (double& v : x) v /= count;

    const auto d = delta.push(x);
    const auto dd = delta2.push(d);
    FeatureFrame f;
    f.index = i;
    for (int c = 0; c < kNumLld; ++c) {
      f.v[c] = static_cast<float>(x[c]);
      f.v[kNumLld + c] = static_cast<float>(d[c]);
      f.v[2 * kNumLld + c] = static_cast<float>(dd[c]);
    }
    frame_out.push_back(f);
    ++frames;
    const std::uint64_t next_first = first_row_of_frame(frames);
    while (!row_hist.empty() && row_hist.front().index < next_first) row_hist.pop_front();
  }
}

void Extractor::Impl::trim() {
  std::int64_t keep_from = std::min({shimmer.min_sample_needed(), next20 * dsp::kHopSamples,
                                     next60 * dsp::kHopSamples});
  keep_from = std::max(keep_from, buf_begin);
  const std::int64_t drop = keep_from - buf_begin;
  if (drop >= 32768 && drop * 2 >= static_cast<std::int64_t>(buf.size())) {
    buf.erase(buf.begin(), buf.begin() + drop);
    buf_begin = keep_from;
  }
}

Extractor::Extractor(ExtractorOptions options) {
  if (options.viterbi_buffer_frames < 1 || options.viterbi_buffer_frames > 1000)
    throw std::invalid_argument("viterbi_buffer_frames = " +
                                std::to_string(options.viterbi_buffer_frames) +
                                ": must be 1-1000");
  impl_ = std::make_unique<Impl>(options);
}
Extractor::~Extractor() = default;
Extractor::Extractor(Extractor&&) noexcept = default;
Extractor& Extractor::operator=(Extractor&&) noexcept = default;

void Extractor::accept(const float* samples, std::size_t n) { impl_->accept(samples, n); }

void Extractor::finish() {
  if (impl_->finished) return;
  impl_->viterbi.flush();
  impl_->finished = true;
  impl_->drain_viterbi();
}

std::uint64_t Extractor::samples_accepted() const { return impl_->total; }
std::uint64_t Extractor::rows_ready() const { return impl_->rows; }
std::uint64_t Extractor::frames_ready() const { return impl_->frames; }

std::size_t Extractor::pull(std::vector<FeatureFrame>& out) {
  const std::size_t n = impl_->frame_out.size();
  out.insert(out.end(), impl_->frame_out.begin(), impl_->frame_out.end());
  impl_->frame_out.clear();
  return n;
}

std::size_t Extractor::pull_lld(std::vector<LldRow>& out) {
  const std::size_t n = impl_->lld_out.size();
  out.insert(out.end(), impl_->lld_out.begin(), impl_->lld_out.end());
  impl_->lld_out.clear();
  return n;
}

std::vector<StageLatency> Extractor::latency() const {
  const double viterbi_worst = 10.0 * (impl_->opt.viterbi_buffer_frames - 1);
  return {
      {"30 fps averaging: the frame's last 100 Hz row starts before the frame ends", 0.0, 0.0},
      {"60 ms analysis frame of that row (F0, shimmer, harmonics; 20 ms branch inside it)", 60.0,
       60.0},
      {"Viterbi F0 decision (typical 2 frames, forced after the buffer fills)",
       std::min(20.0, viterbi_worst), viterbi_worst},
      {"sma3nz smoothing over the next row", 10.0, 10.0},
      {"causal delta regression (W = 2, past frames only)", 0.0, 0.0},
  };
}

double Extractor::total_lookahead_ms(bool worst_case) const {
  double t = 0.0;
  for (const StageLatency& s : latency()) t += worst_case ? s.worst_ms : s.typical_ms;
  return t;
}

Features extract(const std::vector<float>& samples_16k, ExtractorOptions options) {
  options.keep_lld = true;
  Extractor ex(options);
  ex.accept(samples_16k.data(), samples_16k.size());
  ex.finish();
  Features f;
  ex.pull_lld(f.lld);
  ex.pull(f.frames);
  return f;
}

}  // namespace behave::features
