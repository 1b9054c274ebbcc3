// Audio sources of the daemon: a WAV (any libsndfile format) played into a stream in real time
// (paced, optionally looped) or as fast as the pipeline takes it (unpaced, for tests), and the
// microphone through PortAudio, whose callback only copies into a preallocated lock-free ring.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "behave/config/daemon_config.hpp"
#include "pipeline.hpp"

namespace behave::daemon {

class FileSource {
 public:
  // Reads the whole file (16 kHz mono after load_audio); throws features::AudioError.
  FileSource(Pipeline& p, const std::string& path, bool paced, bool loop, const std::string& stream_id = "file");
  ~FileSource();
  void start();
  void stop();  // ends the stream ("shutdown") if still open
  bool finished() const { return finished_; }

 private:
  void run();
  Pipeline& p_;
  std::string path_, id_;
  bool paced_, loop_;
  std::vector<float> audio_;
  std::thread th_;
  std::atomic<bool> stop_{false}, finished_{false};
  Pipeline::StreamPtr stream_;
};

// A single-producer single-consumer ring of floats with 64-bit monotonic indices: the audio
// callback writes, the mic thread reads; no lock, no allocation after construction.
class SpscRing {
 public:
  explicit SpscRing(std::size_t capacity);
  // Producer: copies what fits, returns the count written (the rest is an overrun).
  std::size_t write(const float* x, std::size_t n);
  // Consumer: up to max samples into out.
  std::size_t read(float* out, std::size_t max);

 private:
  std::vector<float> buf_;
  std::atomic<std::uint64_t> head_{0}, tail_{0};
};


// True if PortAudio sees at least one input device.
bool microphone_available();
// The input devices, one line each ("index: name (channels, default rate)").
std::vector<std::string> list_input_devices();

class MicSource {
 public:
  // source.mic: device ("" = default input, a number = device index, else a name substring),
  // sample_rate (0 = the device's default), the reopen back-off.
  MicSource(Pipeline& p, config::MicConfig o, Metrics& m);
  ~MicSource();
  void start();  // opens the device (throws std::runtime_error naming it when it cannot)
  void stop();
  // True if stop() left the capture thread blocked in the audio library (the process must then
  // end with _Exit: the library's exit handlers would wait for that thread).
  bool abandoned() const { return abandoned_; }
  // Why the configured microphone is not capturing ("" while it is): for /healthz.
  std::string problem() const;
  // No audio from an open device for this long is a stall: handled as a lost device. A device
  // just opened gets kStartS (through PulseAudio the first periods come in a burst, then nothing
  // for up to a second, then every 20 ms).
  static constexpr double kStallS = 0.5, kStartS = 2.0;
  // Called by PortAudio's callback (sources.cpp) on the audio thread: copies, never blocks.
  static void on_audio(const void* in, unsigned long frames, void* user);

 private:
  void run();
  bool open_device(std::string& error);
  void close_device();
  Pipeline& p_;
  config::MicConfig o_;
  Metrics& m_;
  void* pa_stream_ = nullptr;
  int channels_ = 1;
  double rate_ = 16000;
  bool announced_ = false;  // the device's first opening is logged at info, reopenings at debug
  SpscRing ring_;
  std::atomic<std::uint64_t> overruns_{0};
  std::atomic<bool> stop_{false}, exited_{false};
  bool abandoned_ = false;
  // stop() wakes the reopen wait at once.
  std::mutex wait_mu_;
  std::condition_variable wait_cv_;
  mutable std::mutex problem_mu_;
  std::string problem_;
  std::thread th_;
  Pipeline::StreamPtr stream_;
};

}  // namespace behave::daemon
