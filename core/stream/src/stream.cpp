#include "behave/core/stream.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace behave::core {

namespace {

// Silence appended at the end of a stream so that the features of its last frames see their
// whole look-ahead (features.md §7: at most about 460 ms).
constexpr std::size_t kEndPaddingSamples = features::kSampleRateHz / 2;

std::string ms(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.0f ms", 1000.0 * s);
  return b;
}

CausalSmoothing effective_smoothing(const BehaviourSource& src, const StreamOptions& o) {
  CausalSmoothing s = o.smoothing;
  if (!src.needs_blink_rule()) s.blink.enabled = false;
  const auto r = src.au45_range();
  s.blink.range_min = r[0];
  s.blink.range_max = r[1];
  return s;
}

}  // namespace

std::string StreamLatency::describe() const {
  return source_text + " + features " + ms(features_s) + " + smoother " + ms(smoother_s);
}

StreamLatency stream_latency(const BehaviourSource& src, const StreamOptions& o) {
  StreamLatency l;
  const double frame = 1.0 / kFps;
  if (src.window_frames() > 0) {
    // The newest frame of a window waits for nothing; the oldest it finalises waited hop − 1
    // frames after its own, plus L for the look-ahead: hop + L frames from its centre, rounded up.
    l.source_s = (src.hop_frames() + src.lookahead_frames()) * frame;
    l.source_text = "hop " + ms(src.hop_frames() * frame) + " + model look-ahead " + ms(src.lookahead_frames() * frame);
  } else {
    l.source_s = (src.lookahead_frames() + 1) * frame;
    l.source_text = "source look-ahead " + ms(src.lookahead_frames() * frame) + " + one frame " + ms(frame);
  }
  l.features_s = features::Extractor().total_lookahead_ms(false) / 1000.0;
  if (o.causal_post) l.smoother_s = CausalSmoother(effective_smoothing(src, o)).delay_frames() * frame;
  return l;
}

Stream::Stream(const BehaviourSource& source, const StreamOptions& options, std::uint32_t rate)
    : src_(source), rate_(rate) {
  if (rate < kMinSampleRateHz || rate > kMaxSampleRateHz)
    throw std::invalid_argument("sample rate " + std::to_string(rate) + " Hz: must be " + std::to_string(kMinSampleRateHz) +
                                "-" + std::to_string(kMaxSampleRateHz));
  if (rate != static_cast<std::uint32_t>(features::kSampleRateHz))
    resampler_ = std::make_unique<features::Resampler>(static_cast<int>(rate));
  extractor_ = std::make_unique<features::Extractor>();
  source_ = src_.open();
  tap_ = options.tap_features;
  if (options.causal_post) smoother_ = std::make_unique<CausalSmoother>(effective_smoothing(src_, options));
}

Stream::~Stream() = default;

void Stream::push_audio(const float* x, std::size_t n) {
  if (finished_) throw std::logic_error("Stream::push_audio after finish()");
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i]))
      throw std::invalid_argument("sample " + std::to_string(samples_ + i) + " is not finite");
  samples_ += n;
  if (resampler_) {
    resampled_.clear();
    resampler_->process(x, n, resampled_);
    feed(resampled_.data(), resampled_.size());
  } else {
    feed(x, n);
  }
}

void Stream::feed(const float* x, std::size_t n) {
  if (n) extractor_->accept(x, n);
  drain_features();
}

void Stream::drain_features() {
  std::vector<features::FeatureFrame> frames;
  extractor_->pull(frames);
  for (const auto& f : frames) {
    if (features_in_ >= feature_limit_) break;  // the frames of the end padding
    source_->push(f.v);
    if (tap_) tapped_.push_back(f.v);
    ++features_in_;
  }
  drain_source();
}

void Stream::finish() {
  if (finished_) return;
  finished_ = true;
  // protocols.md §1.3: exactly floor(n·30/rate) frames; the look-ahead is padded with silence.
  feature_limit_ = samples_ * static_cast<std::uint64_t>(kFps) / rate_;
  if (resampler_) {
    resampled_.clear();
    resampler_->flush(resampled_);
    feed(resampled_.data(), resampled_.size());
  }
  const std::vector<float> pad(kEndPaddingSamples, 0.0f);
  extractor_->accept(pad.data(), pad.size());
  extractor_->finish();
  drain_features();
  if (features_in_ < feature_limit_)  // cannot happen with the padding above; never hide it
    throw std::logic_error("Stream::finish: " + std::to_string(features_in_) + " feature frames for " +
                           std::to_string(feature_limit_) + " expected");
  source_->finish();
  drain_source();
}

bool Stream::next_window(std::vector<float>& x, std::uint64_t& j) { return source_->next_window(x, j); }

void Stream::accept(std::uint64_t j, const float* y) {
  source_->accept(j, y);
  drain_source();
}

void Stream::drain_source() {
  raw_.clear();
  source_->pull(raw_);
  for (BehaviourVec v : raw_) {
    if (!std::all_of(v.begin(), v.end(), [](float a) { return std::isfinite(a); })) {
      v = raw_frames_ ? last_raw_ : neutral_values();
      ++replaced_;
    }
    last_raw_ = v;
    ++raw_frames_;
    if (smoother_) {
      BehaviourFrame f;
      if (smoother_->push(v, f.v)) {
        f.seq = next_seq_++;
        ready_.push_back(f);
      }
    } else {
      ready_.push_back({next_seq_++, v});
    }
  }
  if (finished_ && !flushed_ && source_->done()) {
    // Hold the last frame through the smoothers' delay: N frames in, N frames out.
    if (smoother_)
      for (const auto& v : smoother_->flush())
        if (next_seq_ < raw_frames_) ready_.push_back({next_seq_++, v});
    flushed_ = true;
  }
}

std::size_t Stream::pull(std::vector<BehaviourFrame>& out) {
  const std::size_t n = ready_.size();
  out.insert(out.end(), ready_.begin(), ready_.end());
  ready_.clear();
  return n;
}

std::size_t Stream::pull_features(std::vector<FeatureVec>& out) {
  const std::size_t n = tapped_.size();
  out.insert(out.end(), tapped_.begin(), tapped_.end());
  tapped_.clear();
  return n;
}

bool Stream::done() const { return flushed_ && ready_.empty(); }

std::vector<BehaviourFrame> run_offline(const BehaviourSource& source, const StreamOptions& options,
                                        const std::vector<float>& samples, std::uint32_t rate, int batch,
                                        const std::function<void(double)>& progress) {
  if (batch < 1) throw std::invalid_argument("run_offline: batch must be at least 1");
  Stream s(source, options, rate);
  s.push_audio(samples.data(), samples.size());
  s.finish();
  std::vector<BehaviourFrame> out;
  s.pull(out);
  const int T = source.window_frames();
  if (T > 0) {
    // Windows 0 … j*(N − 1), model.md §10.
    const auto n = static_cast<std::int64_t>(samples.size() * static_cast<std::uint64_t>(kFps) / rate);
    const std::int64_t H = source.hop_frames(), L = source.lookahead_frames();
    const std::int64_t total = n == 0 ? 0 : std::max<std::int64_t>(0, (n - 1 + L - (H - 1) + H - 1) / H) + 1;
    std::int64_t done = 0;
    run_due_windows(s, source, batch, [&](std::size_t nb) {
      s.pull(out);
      done += static_cast<std::int64_t>(nb);
      if (progress && total > 0) progress(std::min(1.0, double(done) / double(total)));
    });
  }
  s.pull(out);
  if (!s.done()) throw std::logic_error("run_offline: the stream did not finish");
  return out;
}

}  // namespace behave::core
