#include "pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <spdlog/spdlog.h>

#include "behave/core/stream_generator.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace behave::daemon {

namespace {
constexpr double kFps = 30.0;
constexpr std::uint64_t kNoLimit = ~std::uint64_t{0};
using Clock = std::chrono::steady_clock;
}  // namespace

struct Pipeline::Stream {
  StreamInfo info;
  // Shared with the sources (under mu).
  mutable std::mutex mu;
  std::vector<float> input;          // client-rate samples not yet processed
  std::uint64_t samples_in = 0;      // received at the client rate: the stream clock
  bool closing = false;
  std::string reason;
  std::atomic<bool> busy{false}, ended{false};
  // Worker state (one worker at a time, guarded by busy).
  std::unique_ptr<features::Resampler> resampler;
  features::Extractor extractor;
  std::unique_ptr<core::StreamGenerator> gen;
  std::unique_ptr<core::RulesStreamer> rules;
  std::unique_ptr<core::CausalSmoother> smoother;
  std::vector<float> resampled;
  std::vector<features::FeatureFrame> feats;
  std::vector<core::BehaviourFrame> pending;  // computed, waiting for their release time
  std::uint64_t raw_frames = 0, next_seq = 0, sent = 0, replaced = 0;
  core::BehaviourVec last_raw{};
  bool input_finished = false, tail_done = false;
  std::uint64_t frame_limit = ~std::uint64_t{0};  // set at close: N = floor(n·30/rate)
  Clock::time_point opened = Clock::now();
};

Pipeline::Pipeline(const core::Model* model, PipelineOptions options, Metrics& metrics)
    : model_(model), opt_(std::move(options)), metrics_(metrics) {
  if (model_) core::check_stitch_options(opt_.stitch, model_->window_frames());
  if (opt_.smoothing && model_) {
    core::CausalSmoother probe(opt_.smooth);
    smoother_delay_ = probe.delay_frames();
  }
  const double feature_ms = features::Extractor().total_lookahead_ms(false);
  char b[200];
  if (model_) {
    latency_s_ = (opt_.stitch.hop_frames + opt_.stitch.lookahead_frames + smoother_delay_) / kFps + feature_ms / 1000.0 + 0.02;
    std::snprintf(b, sizeof b, "hop %.0f ms + model look-ahead %.0f ms + features %.0f ms + smoother %.0f ms + compute 20 ms",
                  1000 * opt_.stitch.hop_frames / kFps, 1000 * opt_.stitch.lookahead_frames / kFps, feature_ms,
                  1000 * smoother_delay_ / kFps);
  } else {
    core::RulesStreamer r(opt_.rules);
    latency_s_ = r.lookahead_seconds() + feature_ms / 1000.0 + 1.0 / kFps + 0.02;
    std::snprintf(b, sizeof b, "rules look-ahead %.0f ms + features %.0f ms + one frame 33 ms + compute 20 ms",
                  1000 * r.lookahead_seconds(), feature_ms);
  }
  latency_breakdown_ = b;
  metrics_.set("behave_algorithmic_latency_seconds", "", latency_s_, "Announced latency D (hello.latency_s)");
}

Pipeline::~Pipeline() { stop(); }

void Pipeline::add_sink(Sink* s) { sinks_.push_back(s); }

void Pipeline::start() {
  running_ = true;
  for (int i = 0; i < std::max(1, opt_.workers); ++i) workers_.emplace_back([this] { worker_loop(); });
}

void Pipeline::stop() {
  if (!running_) return;
  std::vector<StreamPtr> open;
  {
    std::lock_guard<std::mutex> l(mu_);
    open = streams_;
  }
  for (auto& s : open) close(*s, "shutdown");
  // Bounded drain: the workers finish every stream (their tails are short).
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  for (;;) {
    {
      std::lock_guard<std::mutex> l(mu_);
      if (streams_.empty() || Clock::now() > deadline) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    running_ = false;
    ++work_seq_;
  }
  cv_.notify_all();
  for (auto& w : workers_) w.join();
  workers_.clear();
}

std::string Pipeline::hello_json(const StreamInfo& s, bool active) const {
  core::HelloInfo h;
  h.daemon = opt_.daemon;
  h.model = opt_.model_name;
  h.latency_s = latency_s_;
  h.stream_id = s.id;
  h.epoch = active ? s.epoch : 0;
  h.active = active;
  h.source = s.source;
  h.sample_rate = s.sample_rate;
  return core::hello_json(h);
}

Pipeline::StreamPtr Pipeline::open(const std::string& id, const std::string& source, std::uint32_t rate, bool is_ingest,
                                   std::string& error) {
  auto s = std::make_shared<Stream>();
  {
    std::lock_guard<std::mutex> l(mu_);
    for (const auto& o : streams_)
      if (o->info.id == id) {
        error = "stream_busy";
        return nullptr;
      }
    std::uint64_t epoch = 1;
    bool found = false;
    for (auto& [name, e] : epochs_)
      if (name == id) {
        epoch = ++e;
        found = true;
      }
    if (!found) epochs_.emplace_back(id, 1);
    s->info = {id, epoch, source, rate, is_ingest};
  }
  if (rate != 16000) s->resampler = std::make_unique<features::Resampler>(static_cast<int>(rate));
  if (model_) s->gen = std::make_unique<core::StreamGenerator>(*model_, opt_.stitch);
  else s->rules = std::make_unique<core::RulesStreamer>(opt_.rules);
  if (opt_.smoothing && model_) s->smoother = std::make_unique<core::CausalSmoother>(opt_.smooth);
  const std::string hello = hello_json(s->info, true);
  for (Sink* k : sinks_) k->hello(s->info, hello);
  {
    std::lock_guard<std::mutex> l(mu_);
    streams_.push_back(s);
  }
  metrics_.add("behave_streams_started_total", "source=\"" + source + "\"", 1, "Streams opened");
  spdlog::info("stream {} epoch {} opened ({}, {} Hz)", id, s->info.epoch, source, rate);
  return s;
}

void Pipeline::push(Stream& s, const float* mono, std::size_t n) {
  if (n == 0) return;
  {
    std::lock_guard<std::mutex> l(s.mu);
    if (s.closing) return;
    s.input.insert(s.input.end(), mono, mono + n);
    s.samples_in += n;
    // WebSocket ingest waits instead (the server stops reading above ws.ingest_buffer_s).
    const auto cap = static_cast<std::size_t>(opt_.max_buffer_s * s.info.sample_rate);
    if (s.info.source != "ws" && s.input.size() > cap) {  // the worker fell behind: drop the oldest audio, counted
      const std::size_t drop = s.input.size() - cap;
      s.input.erase(s.input.begin(), s.input.begin() + static_cast<std::ptrdiff_t>(drop));
      metrics_.add("behave_audio_dropped_seconds_total", "source=\"" + s.info.source + "\"",
                   static_cast<double>(drop) / s.info.sample_rate, "Audio dropped because processing fell behind");
    }
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    ++work_seq_;
  }
  cv_.notify_one();
}

double Pipeline::buffered_seconds(const Stream& s) const {
  std::lock_guard<std::mutex> l(s.mu);
  return static_cast<double>(s.input.size()) / s.info.sample_rate;
}

void Pipeline::close(Stream& s, const std::string& reason) {
  {
    std::lock_guard<std::mutex> l(s.mu);
    if (s.closing) return;
    s.closing = true;
    s.reason = reason;
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    ++work_seq_;
  }
  cv_.notify_all();
}

bool Pipeline::ended(const Stream& s) const { return s.ended; }
const StreamInfo& Pipeline::info(const Stream& s) const { return s.info; }

std::size_t Pipeline::active_streams() const {
  std::lock_guard<std::mutex> l(mu_);
  return streams_.size();
}

void Pipeline::worker_loop() {
  std::uint64_t seen = 0;
  std::vector<std::pair<Stream*, std::uint64_t>> windows;
  std::vector<float> xbatch, ybatch;
  std::vector<std::uint64_t> idx;
  std::vector<std::pair<std::uint64_t, core::BehaviourVec>> raw;
  for (;;) {
    std::vector<StreamPtr> snap;
    {
      std::unique_lock<std::mutex> l(mu_);
      cv_.wait_for(l, std::chrono::milliseconds(20), [&] { return work_seq_ != seen || !running_; });
      if (!running_) return;
      seen = work_seq_;
      snap = streams_;
    }
    windows.clear();
    xbatch.clear();
    std::vector<Stream*> mine;
    for (auto& sp : snap) {
      bool expected = false;
      if (!sp->busy.compare_exchange_strong(expected, true)) continue;  // another worker has it
      mine.push_back(sp.get());
      try {
        process(*sp, windows, xbatch);
      } catch (const std::exception& e) {
        spdlog::error("stream {}: {}", sp->info.id, e.what());
        metrics_.add("behave_stream_errors_total", "source=\"" + sp->info.source + "\"", 1, "Streams failed in the pipeline");
        std::lock_guard<std::mutex> l(sp->mu);
        sp->closing = true;
        sp->reason = "stop";
      }
    }
    // One inference for every window due now, in chunks of batch_max.
    if (model_ && !windows.empty()) {
      const int T = model_->window_frames();
      const std::size_t per_x = static_cast<std::size_t>(T) * 27, per_y = static_cast<std::size_t>(T) * 28;
      for (std::size_t b0 = 0; b0 < windows.size(); b0 += static_cast<std::size_t>(opt_.batch_max)) {
        const std::size_t nb = std::min(windows.size() - b0, static_cast<std::size_t>(opt_.batch_max));
        ybatch.resize(nb * per_y);
        idx.resize(nb);
        for (std::size_t b = 0; b < nb; ++b) idx[b] = windows[b0 + b].second;
        const auto t0 = Clock::now();
        model_->run_normalised(xbatch.data() + b0 * per_x, static_cast<int>(nb), T, ybatch.data(), opt_.stitch.inference,
                               idx.data());
        const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
        metrics_.observe("behave_inference_seconds", dt, "One batched inference call");
        metrics_.add("behave_windows_total", "", static_cast<double>(nb), "Windows run through the generator");
        metrics_.set("behave_last_batch_size", "", static_cast<double>(nb), "Windows in the last inference call");
        for (std::size_t b = 0; b < nb; ++b) {
          Stream& s = *windows[b0 + b].first;
          raw.clear();
          s.gen->accept(windows[b0 + b].second, ybatch.data() + b * per_y, raw);
          finish_frames(s, raw);
        }
      }
    }
    for (Stream* s : mine) {
      bool closing;
      {
        std::lock_guard<std::mutex> l(s->mu);
        closing = s->closing && s->input.empty();
      }
      const bool done = closing && s->input_finished && (s->gen ? s->gen->done() : true);
      if (done && !s->tail_done) {
        // Hold the last frame through the smoother's delay, as behave generate --smoothing causal does,
        // so the stream gives exactly as many frames as it had feature frames.
        if (s->smoother)
          for (const auto& f : s->smoother->flush()) s->pending.push_back({s->next_seq++, f});
        while (s->next_seq > s->raw_frames) {
          s->pending.pop_back();
          --s->next_seq;
        }
        s->tail_done = true;
      }
      release(*s, done);
      if (done) emit_end(*s);
      s->busy = false;
    }
  }
}

bool Pipeline::process(Stream& s, std::vector<std::pair<Stream*, std::uint64_t>>& windows, std::vector<float>& xbatch) {
  std::vector<float> in;
  bool closing;
  {
    std::lock_guard<std::mutex> l(s.mu);
    in.swap(s.input);
    closing = s.closing;
  }
  auto feed = [&](const float* x, std::size_t n) { s.extractor.accept(x, n); };
  if (!in.empty()) {
    if (s.resampler) {
      s.resampled.clear();
      s.resampler->process(in.data(), in.size(), s.resampled);
      feed(s.resampled.data(), s.resampled.size());
    } else {
      feed(in.data(), in.size());
    }
  }
  if (closing && !s.input_finished) {
    if (s.resampler) {
      s.resampled.clear();
      s.resampler->flush(s.resampled);
      feed(s.resampled.data(), s.resampled.size());
    }
    // protocols.md §1.3: the look-ahead is padded with silence and exactly
    // N = floor(n·30/sample_rate) frames precede `end`.
    const std::vector<float> pad(16000 / 2, 0.0f);
    feed(pad.data(), pad.size());
    s.extractor.finish();
    std::lock_guard<std::mutex> l(s.mu);
    s.frame_limit = s.samples_in * 30 / s.info.sample_rate;
  }
  s.feats.clear();
  s.extractor.pull(s.feats);
  if (s.frame_limit != kNoLimit) {  // drop the frames of the padding
    const std::uint64_t before = s.extractor.frames_ready() - s.feats.size();
    if (before >= s.frame_limit) s.feats.clear();
    else if (before + s.feats.size() > s.frame_limit) s.feats.resize(static_cast<std::size_t>(s.frame_limit - before));
  }
  std::vector<std::pair<std::uint64_t, core::BehaviourVec>> raw;
  if (s.gen) {
    for (const auto& f : s.feats) s.gen->push(f.v);
    if (closing && !s.input_finished) s.gen->finish();
    std::vector<float> x;
    std::uint64_t j = 0;
    while (s.gen->next_window(x, j)) {
      windows.emplace_back(&s, j);
      xbatch.insert(xbatch.end(), x.begin(), x.end());
    }
  } else {
    const int la = s.rules->lookahead_frames();
    for (const auto& f : s.feats) {
      const auto y = s.rules->push(f.v);
      // The rules streamer answers its first `la` pushes with neutral frames that precede
      // frame 0 (its look-ahead filling up); they are not emitted.
      if (s.rules->frames_pushed() > static_cast<std::uint64_t>(la)) raw.emplace_back(s.rules->frames_pushed() - la - 1, y);
    }
    if (closing && !s.input_finished) {
      const std::uint64_t base = s.rules->frames_pushed() > static_cast<std::uint64_t>(la) ? s.rules->frames_pushed() - la : 0;
      const auto rest = s.rules->finish();
      for (std::size_t k = 0; k < rest.size(); ++k) raw.emplace_back(base + k, rest[k]);
    }
    finish_frames(s, raw);
  }
  if (closing) s.input_finished = true;
  return true;
}

void Pipeline::finish_frames(Stream& s, const std::vector<std::pair<std::uint64_t, core::BehaviourVec>>& raw) {
  for (const auto& [t, v0] : raw) {
    core::BehaviourVec v = v0;
    bool finite = true;
    for (const float x : v) finite = finite && std::isfinite(x);
    if (!finite) {  // protocols.md §1.3: replaced by the previous frame, logged and counted
      v = s.raw_frames ? s.last_raw : core::neutral_values();
      if (s.replaced++ == 0) spdlog::warn("stream {}: non-finite model output at frame {} replaced", s.info.id, t);
      metrics_.add("behave_nonfinite_frames_total", "", 1, "Model frames replaced because not finite");
    }
    s.last_raw = v;
    ++s.raw_frames;
    if (s.smoother) {
      core::BehaviourVec o{};
      if (s.smoother->push(v, o)) s.pending.push_back({s.next_seq++, o});
    } else {
      s.pending.push_back({s.next_seq++, v});
    }
  }
}

void Pipeline::release(Stream& s, bool all) {
  std::uint64_t samples;
  {
    std::lock_guard<std::mutex> l(s.mu);
    samples = s.samples_in;
  }
  const double clock = static_cast<double>(samples) / s.info.sample_rate;
  std::size_t k = 0;
  for (; k < s.pending.size(); ++k) {
    const core::BehaviourFrame& f = s.pending[k];
    const double t = (static_cast<double>(f.seq) + 0.5) / kFps;
    if (!all && t + latency_s_ > clock) break;
    auto json = std::make_shared<const std::string>(core::frame_json(f));
    for (Sink* sk : sinks_) sk->frame(s.info, f, json);
    ++s.sent;
  }
  if (k > 0) {
    s.pending.erase(s.pending.begin(), s.pending.begin() + static_cast<std::ptrdiff_t>(k));
    metrics_.add("behave_frames_total", "source=\"" + s.info.source + "\"", static_cast<double>(k), "Frames sent");
  }
}

void Pipeline::emit_end(Stream& s) {
  if (s.ended) return;
  core::EndInfo e;
  e.stream = s.info.id;
  e.epoch = s.info.epoch;
  e.frames = s.sent;
  {
    std::lock_guard<std::mutex> l(s.mu);
    e.duration_s = static_cast<double>(s.samples_in) / s.info.sample_rate;
    e.reason = s.reason;
  }
  const std::string json = core::end_json(e);
  for (Sink* k : sinks_) k->end(s.info, json);
  spdlog::info("stream {} epoch {} ended ({}): {} frames, {:.2f} s", s.info.id, s.info.epoch, e.reason, e.frames, e.duration_s);
  s.ended = true;
  std::lock_guard<std::mutex> l(mu_);
  std::erase_if(streams_, [&](const StreamPtr& p) { return p.get() == &s; });
}

}  // namespace behave::daemon
