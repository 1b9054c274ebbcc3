#include "sources.hpp"

#include <fcntl.h>
#include <portaudio.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include <spdlog/spdlog.h>

#include "behave/features/audio.hpp"

namespace behave::daemon {

namespace {
using Clock = std::chrono::steady_clock;
constexpr std::size_t kChunk = 320;  // 20 ms at 16 kHz
}  // namespace

// ---- File ------------------------------------------------------------------------------------

FileSource::FileSource(Pipeline& p, const std::string& path, bool paced, bool loop, const std::string& id)
    : p_(p), path_(path), id_(id), paced_(paced), loop_(loop) {
  audio_ = features::load_audio(path);
  if (audio_.empty()) throw features::AudioError(path + ": no audio");
}

FileSource::~FileSource() { stop(); }

void FileSource::start() {
  std::string err;
  stream_ = p_.open(id_, "file", 16000, false, err);  // source kind "file", whatever the id
  if (!stream_) throw std::runtime_error("file source: stream " + id_ + ": " + err);
  th_ = std::thread([this] { run(); });
}

void FileSource::stop() {
  stop_ = true;
  if (th_.joinable()) th_.join();
  if (stream_) {
    p_.close(*stream_, "shutdown");  // a no-op if the file already ended the stream ("stop")
    stream_.reset();
  }
}

void FileSource::run() {
  const auto t0 = Clock::now();
  std::uint64_t sent = 0;
  std::size_t pos = 0;
  while (!stop_) {
    if (pos >= audio_.size()) {
      if (!loop_) break;
      pos = 0;
    }
    const std::size_t n = std::min(kChunk, audio_.size() - pos);
    if (paced_) {
      const auto due = t0 + std::chrono::microseconds(static_cast<std::int64_t>(sent * 1e6 / 16000.0));
      std::this_thread::sleep_until(due);
    } else {
      // As fast as the pipeline takes it, never dropping: wait while it holds a second.
      while (!stop_ && p_.buffered_seconds(*stream_) > 1.0) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    p_.push(*stream_, audio_.data() + pos, n);
    pos += n;
    sent += n;
  }
  if (!stop_) {
    p_.close(*stream_, "stop");
    finished_ = true;
  }
}

// ---- Ring --------------------------------------------------------------------------------------

SpscRing::SpscRing(std::size_t capacity) : buf_(capacity) {}

std::size_t SpscRing::write(const float* x, std::size_t n) {
  const std::uint64_t h = head_.load(std::memory_order_relaxed), t = tail_.load(std::memory_order_acquire);
  const std::size_t room = buf_.size() - static_cast<std::size_t>(h - t);
  const std::size_t k = std::min(room, n);
  for (std::size_t i = 0; i < k; ++i) buf_[(h + i) % buf_.size()] = x[i];
  head_.store(h + k, std::memory_order_release);
  return k;
}

std::size_t SpscRing::read(float* out, std::size_t max) {
  const std::uint64_t t = tail_.load(std::memory_order_relaxed), h = head_.load(std::memory_order_acquire);
  const std::size_t k = std::min(static_cast<std::size_t>(h - t), max);
  for (std::size_t i = 0; i < k; ++i) out[i] = buf_[(t + i) % buf_.size()];
  tail_.store(t + k, std::memory_order_release);
  return k;
}

// ---- Microphone --------------------------------------------------------------------------------

namespace {
// PortAudio's ALSA back end prints a screen of "cannot find card" lines to stderr while it
// enumerates devices on a machine without a sound card: silence stderr during Pa_Initialize
// (start-up only; nothing else logs at that moment).
PaError quiet_initialize() {
  std::fflush(stderr);
  const int saved = ::dup(2);
  const int null = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
  if (saved >= 0 && null >= 0) ::dup2(null, 2);
  const PaError e = Pa_Initialize();
  if (saved >= 0) {
    ::dup2(saved, 2);
    ::close(saved);
  }
  if (null >= 0) ::close(null);
  return e;
}

struct PaScope {
  bool ok;
  PaScope() : ok(quiet_initialize() == paNoError) {}
  ~PaScope() {
    if (ok) Pa_Terminate();
  }
};
}  // namespace

bool microphone_available() {
  PaScope pa;
  return pa.ok && Pa_GetDefaultInputDevice() != paNoDevice;
}

std::vector<std::string> list_input_devices() {
  PaScope pa;
  std::vector<std::string> out;
  if (!pa.ok) return out;
  const int n = Pa_GetDeviceCount();
  for (int i = 0; i < n; ++i) {
    const PaDeviceInfo* d = Pa_GetDeviceInfo(i);
    if (!d || d->maxInputChannels < 1) continue;
    char b[320];
    std::snprintf(b, sizeof b, "%d: %s (%d input channels, default %.0f Hz)%s", i, d->name, d->maxInputChannels,
                  d->defaultSampleRate, i == Pa_GetDefaultInputDevice() ? " [default]" : "");
    out.emplace_back(b);
  }
  return out;
}

MicSource::MicSource(Pipeline& p, config::MicConfig o, Metrics& m) : p_(p), o_(std::move(o)), m_(m), ring_(48000 * 4) {}

MicSource::~MicSource() { stop(); }

namespace {
int pa_callback(const void* in, void*, unsigned long frames, const PaStreamCallbackTimeInfo*, PaStreamCallbackFlags,
                void* user) {
  MicSource::on_audio(in, frames, user);
  return paContinue;
}
}  // namespace

void MicSource::on_audio(const void* in, unsigned long frames, void* user) {
  // The audio thread: mono mix into a small stack buffer, copy into the ring, count overruns.
  auto* self = static_cast<MicSource*>(user);
  const auto* x = static_cast<const float*>(in);
  if (!x) return;
  float mono[512];
  unsigned long done = 0;
  while (done < frames) {
    const unsigned long k = std::min<unsigned long>(512, frames - done);
    for (unsigned long i = 0; i < k; ++i) {
      float s = 0;
      for (int c = 0; c < self->channels_; ++c) s += x[(done + i) * static_cast<unsigned long>(self->channels_) + static_cast<unsigned long>(c)];
      mono[i] = s / static_cast<float>(self->channels_);
    }
    const std::size_t w = self->ring_.write(mono, k);
    if (w < k) self->overruns_.fetch_add(k - w, std::memory_order_relaxed);
    done += k;
  }
}

bool MicSource::open_device(std::string& error) {
  int dev = Pa_GetDefaultInputDevice();
  if (!o_.device.empty()) {
    char* end = nullptr;
    const long idx = std::strtol(o_.device.c_str(), &end, 10);
    if (end && *end == '\0') {
      dev = static_cast<int>(idx);
    } else {
      dev = paNoDevice;
      for (int i = 0; i < Pa_GetDeviceCount(); ++i) {
        const PaDeviceInfo* d = Pa_GetDeviceInfo(i);
        if (d && d->maxInputChannels > 0 && std::string(d->name).find(o_.device) != std::string::npos) {
          dev = i;
          break;
        }
      }
    }
  }
  const PaDeviceInfo* info = dev >= 0 && dev < Pa_GetDeviceCount() ? Pa_GetDeviceInfo(dev) : nullptr;
  if (!info || info->maxInputChannels < 1) {
    error = o_.device.empty() ? "no default input device" : "no input device matches \"" + o_.device + "\" (behaved --list-devices)";
    return false;
  }
  channels_ = std::min(info->maxInputChannels, 2);
  // Rate negotiation: the configured rate, else 16 kHz if the device takes it, else its default.
  std::vector<double> rates;
  if (o_.sample_rate > 0) rates.push_back(o_.sample_rate);
  else rates = {16000.0, info->defaultSampleRate};
  PaStreamParameters ip{dev, channels_, paFloat32, info->defaultLowInputLatency, nullptr};
  for (const double r : rates) {
    if (Pa_IsFormatSupported(&ip, nullptr, r) != paFormatIsSupported) continue;
    PaStream* s = nullptr;
    const PaError e = Pa_OpenStream(&s, &ip, nullptr, r, 320, paNoFlag, &pa_callback, this);
    if (e != paNoError) {
      error = Pa_GetErrorText(e);
      continue;
    }
    if (Pa_StartStream(s) != paNoError) {
      Pa_CloseStream(s);
      continue;
    }
    pa_stream_ = s;
    rate_ = r;
    if (!announced_) spdlog::info("microphone: {} at {:.0f} Hz, {} channel(s)", info->name, r, channels_);
    else spdlog::debug("microphone: {} reopened at {:.0f} Hz, {} channel(s)", info->name, r, channels_);
    announced_ = true;
    return true;
  }
  if (error.empty()) error = std::string(info->name) + ": none of the sample rates is supported";
  return false;
}

void MicSource::close_device() {
  if (pa_stream_) {
    Pa_StopStream(static_cast<PaStream*>(pa_stream_));
    Pa_CloseStream(static_cast<PaStream*>(pa_stream_));
    pa_stream_ = nullptr;
  }
}

void MicSource::start() {
  if (quiet_initialize() != paNoError) throw std::runtime_error("PortAudio cannot be initialised");
  std::string err;
  if (!open_device(err)) {
    Pa_Terminate();
    throw std::runtime_error("microphone: " + err);
  }
  stream_ = p_.open("mic", "mic", static_cast<std::uint32_t>(rate_), false, err);
  if (!stream_) {
    close_device();
    Pa_Terminate();
    throw std::runtime_error("microphone: stream mic: " + err);
  }
  th_ = std::thread([this] { run(); });
}

std::string MicSource::problem() const {
  std::lock_guard<std::mutex> l(problem_mu_);
  return problem_;
}

void MicSource::run() {
  // On the way out, the device is closed here, not in stop(): with a hung server that can
  // block, and stop() only waits for this thread so long.
  struct Exit {
    MicSource& m;
    ~Exit() {
      m.close_device();
      m.exited_ = true;
    }
  } exit_flag{*this};
  // States: capturing (device and stream open); lost (no device: wait, then try to reopen);
  // reopened (device open, no audio yet: the stream opens with the first audio, so that a device
  // that opens but stays silent makes no empty epochs).
  using Clock = std::chrono::steady_clock;
  const auto stall = std::chrono::duration<double>(kStallS), start = std::chrono::duration<double>(kStartS);
  std::vector<float> buf(4096);
  double backoff = o_.reopen_backoff_s;
  std::uint64_t reported = 0, attempts = 0;
  auto last_audio = Clock::now(), opened = Clock::now();
  const auto set_problem = [&](std::string p) {
    std::lock_guard<std::mutex> l(problem_mu_);
    problem_ = std::move(p);
  };
  while (!stop_) {
    if (pa_stream_) {
      std::string why;
      if (Pa_IsStreamActive(static_cast<PaStream*>(pa_stream_)) != 1) why = "the capture stream stopped";
      else if (Clock::now() - last_audio > (Clock::now() - opened < start ? start : stall))
        why = "no audio for " + std::to_string(static_cast<int>(kStallS * 1000)) + " ms (capture stalled)";
      if (!why.empty()) {
        if (stream_) {  // capturing: end the stream (its frames so far go out)
          spdlog::warn("microphone lost: {}; reopening every {:.2f}-{:.2f} s", why, o_.reopen_backoff_s, o_.reopen_backoff_max_s);
          set_problem("microphone lost: " + why);
          m_.add("behave_mic_lost_total", "", 1, "Times the microphone was lost or stalled");
          // What the callback had captured still belongs to this stream.
          for (std::size_t n; (n = ring_.read(buf.data(), buf.size())) > 0;) p_.push(*stream_, buf.data(), n);
          p_.close(*stream_, "device_lost");  // protocols.md's reason for a stall as for a loss; the log says which
          stream_.reset();
          attempts = 0;
          backoff = o_.reopen_backoff_s;
        } else {  // reopened, but no audio came
          spdlog::debug("microphone: attempt {}: {}", attempts, why);
          backoff = std::min(backoff * 2, o_.reopen_backoff_max_s);
        }
        // Last: with a hung server, stopping the device can block until the server wakes up.
        close_device();
        continue;
      }
      const std::size_t n = ring_.read(buf.data(), buf.size());
      if (n > 0) {
        last_audio = Clock::now();
        if (!stream_) {
          std::string err;
          stream_ = p_.open("mic", "mic", static_cast<std::uint32_t>(rate_), false, err);
          if (stream_) {
            spdlog::info("microphone back after {} attempt(s)", attempts);
            set_problem("");
            backoff = o_.reopen_backoff_s;
          } else {
            spdlog::warn("microphone: stream mic: {}", err);
          }
        }
        if (stream_) p_.push(*stream_, buf.data(), n);
      }
      const std::uint64_t o = overruns_.load();
      if (o != reported) {
        m_.add("behave_audio_dropped_seconds_total", "source=\"mic\"", static_cast<double>(o - reported) / rate_);
        reported = o;
      }
      if (n == 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    {  // lost: wait (SIGTERM wakes it), then try the device again
      std::unique_lock<std::mutex> l(wait_mu_);
      wait_cv_.wait_for(l, std::chrono::duration<double>(backoff), [&] { return stop_.load(); });
    }
    if (stop_) break;  // no further attempt after SIGTERM
    std::string err;
    ++attempts;
    if (open_device(err)) {
      last_audio = opened = Clock::now();  // it has kStartS to deliver steady audio
      continue;
    }
    backoff = std::min(backoff * 2, o_.reopen_backoff_max_s);
    set_problem("microphone lost: " + err);
    // Every attempt at debug; at info the first and every 10th, with the next delay.
    if (attempts == 1 || attempts % 10 == 0)
      spdlog::info("microphone: attempt {} failed ({}); next in {:.1f} s", attempts, err, backoff);
    else
      spdlog::debug("microphone: attempt {} failed ({}); next in {:.1f} s", attempts, err, backoff);
  }
}

void MicSource::stop() {
  if (stop_.exchange(true) || !th_.joinable()) return;  // stopped, or never started
  {
    std::lock_guard<std::mutex> l(wait_mu_);
  }
  wait_cv_.notify_all();
  // A hung sound server can block the capture thread inside PortAudio (opening or stopping a
  // device): SIGTERM must not wait for it. After 0.5 s the thread is left to the process's exit.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
  while (!exited_ && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  if (!exited_) {
    spdlog::warn("microphone: the capture thread is blocked in the audio library; not waiting for it");
    th_.detach();
    abandoned_ = true;
    return;
  }
  th_.join();  // it closed the device (on its way out, within the deadline)
  if (stream_) p_.close(*stream_, "shutdown");
  Pa_Terminate();
}

}  // namespace behave::daemon
