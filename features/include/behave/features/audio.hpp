// Audio input for the front end: files via libsndfile (WAV, FLAC, Ogg, …; 8/16/24/32-bit
// integer and float), downmixed to mono by averaging, resampled to 16 kHz with libsoxr
// ("very high quality"), validated.
//
// Thread safety: a Resampler belongs to one thread; load_audio() is reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace behave::features {

// Every problem with an input file: the message names the file and what is wrong.
class AudioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

inline constexpr int kMinInputRateHz = 8000;
inline constexpr int kMaxInputRateHz = 384000;
inline constexpr int kMaxChannels = 64;
// Float samples beyond ±16 (24 dB above full scale) are refused: not audio.
inline constexpr float kMaxFloatSample = 16.0f;

struct AudioInfo {
  std::string path;
  int sample_rate = 0;
  int channels = 0;
  std::int64_t frames = 0;      // sample frames in the file
  std::string format;           // e.g. "WAV PCM 16-bit"
  double duration_s() const { return sample_rate > 0 ? double(frames) / sample_rate : 0.0; }
};

// Reads the header only.
AudioInfo probe_audio(const std::string& path);

// Reads the whole file as 16 kHz mono float (16-bit PCM q becomes q/32767, as openSMILE
// scales it; features.md §2). Throws AudioError for a missing, unreadable, empty, truncated or
// non-audio file, zero or too many channels, a sample rate outside [8000, 384000] Hz, a
// NaN/Inf sample or a float sample beyond ±kMaxFloatSample (with its index), or audio too short
// to give one sample at 16 kHz.
std::vector<float> load_audio(const std::string& path, AudioInfo* info = nullptr);
// The same for a file held in memory (libsndfile's virtual I/O; the fuzzer's entry); errors name
// `label` where load_audio names the path.
std::vector<float> load_audio_memory(const void* data, std::size_t size, const std::string& label,
                                     AudioInfo* info = nullptr);

// Streaming band-limited resampler to 16 kHz (libsoxr, very high quality). At 16 kHz input
// it copies. Output is delay-compensated: offline and streaming give the same samples.
class Resampler {
 public:
  explicit Resampler(int input_rate_hz);
  ~Resampler();
  Resampler(const Resampler&) = delete;
  Resampler& operator=(const Resampler&) = delete;
  int input_rate_hz() const { return in_rate_; }
  // Appends the output for n input samples to out.
  void process(const float* in, std::size_t n, std::vector<float>& out);
  // End of input: appends the remaining output.
  void flush(std::vector<float>& out);

 private:
  int in_rate_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::features
