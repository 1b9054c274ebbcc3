// The streaming acoustic front end: push 16 kHz mono samples in chunks of any size, pull the
// 100 Hz LLD rows and the 30 fps 27-feature frames as they become final (features.md).
//
// Thread safety: an Extractor is one stream's state and belongs to one thread at a time.
// The free functions and constants are safe to use from any thread.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace behave::features {

inline constexpr int kSampleRateHz = 16000;
inline constexpr int kHopSamples = 160;      // one LLD row every 10 ms
inline constexpr int kNumLld = 9;            // the 9 eGeMAPSv02 descriptors
inline constexpr int kNumFeatures = 27;      // base, Δ, ΔΔ
inline constexpr int kFps = 30;
inline constexpr std::string_view kExtractorName = "behave-egemaps-v02-lld";
// Bumped whenever any output value can change; recorded in model bundles.
inline constexpr std::string_view kExtractorVersion = "1.0";

// The FFT library of this build: "FFTW3" or "KissFFT" (CMake option BEHAVE_FFT).
const char* fft_library();

// openSMILE's column names of the 9 descriptors, in the vector's base order (features.md §6).
const std::array<std::string, kNumLld>& lld_names();
// The 27 names: the 9 base names, then `<name>_de`, then `<name>_de_de`.
const std::array<std::string, kNumFeatures>& feature_names();

// One 100 Hz row: index n, timestamp n·10 ms (start of its frames, features.md §3).
struct LldRow {
  std::uint64_t index = 0;
  std::array<float, kNumLld> v{};
  double time_s() const { return static_cast<double>(index) * 0.01; }
};

// One 30 fps frame: index i covers [i/30, (i+1)/30) s.
struct FeatureFrame {
  std::uint64_t index = 0;
  std::array<float, kNumFeatures> v{};
  double start_s() const { return static_cast<double>(index) / kFps; }
};

// The 27 raw values of digital silence: base descriptors of an all-zero signal, deltas 0.
std::array<float, kNumFeatures> silence_features();

// One stage's look-ahead: the future audio it needs beyond its input, in milliseconds.
struct StageLatency {
  std::string stage;
  double typical_ms = 0.0;
  double worst_ms = 0.0;
};

struct ExtractorOptions {
  // Viterbi buffer length in frames (features.md §4.1 step 3); 40 is openSMILE's value and
  // the only one at parity. Smaller values cap the worst-case decision lag.
  int viterbi_buffer_frames = 40;
  // Keep the 100 Hz rows for pull_lld(); off by default (the daemon needs only frames).
  bool keep_lld = false;
};

class Extractor {
 public:
  explicit Extractor(ExtractorOptions options = {});
  ~Extractor();
  Extractor(Extractor&&) noexcept;
  Extractor& operator=(Extractor&&) noexcept;
  Extractor(const Extractor&) = delete;
  Extractor& operator=(const Extractor&) = delete;

  // Append n samples at 16 kHz, full scale ±1. Values must be finite (the caller validates;
  // non-finite input throws std::invalid_argument naming the sample index).
  void accept(const float* samples, std::size_t n);
  // End of input: decides the pending F0 frames and emits the rows and frames that the
  // available audio fully covers. accept() may not be called afterwards.
  void finish();

  std::uint64_t samples_accepted() const;
  // Totals emitted so far (pulled or not).
  std::uint64_t rows_ready() const;
  std::uint64_t frames_ready() const;

  // Move the frames (rows) emitted since the last call to the end of `out`; returns how many.
  std::size_t pull(std::vector<FeatureFrame>& out);
  std::size_t pull_lld(std::vector<LldRow>& out);

  // The look-ahead of each stage, in order, for the 27-vector of a frame relative to the end
  // of that frame; typical and worst-case. total_lookahead_ms() sums them.
  std::vector<StageLatency> latency() const;
  double total_lookahead_ms(bool worst_case) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Offline convenience: run a whole signal through a fresh Extractor.
struct Features {
  std::vector<LldRow> lld;
  std::vector<FeatureFrame> frames;
};
Features extract(const std::vector<float>& samples_16k, ExtractorOptions options = {});

}  // namespace behave::features
