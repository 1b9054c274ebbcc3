#include "pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <deque>
#include <map>
#include <optional>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <spdlog/spdlog.h>

#include "behave/core/formats.hpp"
#include "behave/core/style.hpp"

#include <nlohmann/json.hpp>

namespace behave::daemon {

namespace {
// CPU time of the calling thread (the per-stage accounting: behave_stage_cpu_seconds_total).
double thread_cpu_s() {
  timespec ts{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
constexpr const char* kStageHelp =
    "CPU seconds spent per stage: features (resampling, features, windows), inference, postprocess (stitching, smoothing, "
    "blink), serialise (frame JSON, queueing), release (handing frames to the outputs)";

// What the announced latency adds for computing a hop's windows (measured: a window takes
// 11-15 ms on one core with OpenBLAS, model.md §10).
constexpr double kComputeMarginS = 0.020;
using Seconds = std::chrono::duration<double>;
}  // namespace

// A partner stream's voice (features 0 and 1 of each frame), for its agents: the newest minute.
struct Pipeline::PartnerTrack {
  static constexpr std::size_t kKeepFrames = 60 * core::kFps;
  std::mutex mu;
  std::deque<std::array<float, 2>> v;  // frames [base, total)
  std::uint64_t base = 0, total = 0;
  bool ended = false;
  std::optional<Clock::time_point> anchor;  // the partner's audio time 0 on the daemon's clock
};

struct Pipeline::Stream {
  StreamInfo info;
  // Shared with the sources and the release thread (under mu).
  mutable std::mutex mu;
  std::vector<float> input;          // client-rate samples not yet processed
  std::uint64_t samples_in = 0;      // received at the client rate: the stream clock
  bool closing = false;
  std::string reason;
  std::deque<OutFrame> waiting;      // computed, waiting for their release time
  std::optional<Clock::time_point> anchor;  // the daemon's time of the stream's audio time 0
  bool computed_all = false;         // every frame computed (and handed to computed())
  bool release_now = false;          // shutdown or restart: release what waits without waiting
  std::uint64_t released = 0, late = 0, dropped = 0;
  std::uint64_t filled = 0;          // samples of silence a continuous stream got
  std::atomic<bool> busy{false}, ended{false};
  // A restart of an id whose previous epoch still computes: this epoch takes audio at once but
  // waits, unprocessed and without its hello, until `after` has sent its end (emit_end).
  std::atomic<bool> held{false};
  Stream* after = nullptr;  // under Pipeline::mu_
  // Worker state (one worker at a time, guarded by busy).
  std::unique_ptr<core::Stream> chain;
  std::vector<core::BehaviourFrame> fresh;  // pulled from the chain, not yet queued
  std::uint64_t computed = 0, replaced = 0;
  bool input_finished = false;
  // Conversation (worker state): an agent's stage and its partner's track; a partner's own track.
  std::unique_ptr<core::ConversationStage> conv;
  std::shared_ptr<PartnerTrack> ptrack, own_track;
  std::uint64_t ptrack_read = 0;
  bool ptrack_linked = false, ptrack_ended_fed = false;
  std::vector<core::FeatureVec> feats;
  std::vector<core::ConversationFrame> cframes;
  std::uint64_t partner_missing = 0;
  // Under mu: the style asked for (set_style), taken by the worker.
  core::Style style;
  std::optional<core::Style> pending_style;

  // A continuous stream's frames leave fill_after_s later: audio that comes after a filled gap
  // lands up to that much behind the clock and must still be on time.
  double extra_latency_s = 0;
  Clock::time_point due(std::uint64_t seq, double latency_s) const {
    return *anchor + std::chrono::duration_cast<Clock::duration>(
                         Seconds((static_cast<double>(seq) + 0.5) / core::kFps + latency_s + extra_latency_s));
  }
};

Pipeline::Pipeline(const core::BehaviourSource& source, PipelineOptions options, Metrics& metrics)
    : source_(source), opt_(std::move(options)), metrics_(metrics) {
  const core::StreamLatency l = core::stream_latency(source_, opt_.stream);
  latency_s_ = l.total_s() + kComputeMarginS;
  latency_breakdown_ = l.describe() + " + compute " + std::to_string(static_cast<int>(kComputeMarginS * 1000)) + " ms";
  metrics_.set("behave_algorithmic_latency_seconds", "", latency_s_, "Announced latency D (hello.latency_s)");
  const auto stage = [&](const char* s) { return &metrics_.counter("behave_stage_cpu_seconds_total", std::string("stage=\"") + s + "\"", kStageHelp); };
  hot_.cpu_features = stage("features");
  hot_.cpu_inference = stage("inference");
  hot_.cpu_post = stage("postprocess");
  hot_.cpu_serialise = stage("serialise");
  hot_.cpu_release = stage("release");
  hot_.audio_s = &metrics_.counter("behave_audio_seconds_total", "", "Seconds of audio processed (every stream)");
  hot_.windows = &metrics_.counter("behave_windows_total", "", "Windows run through the generator");
  hot_.last_batch = &metrics_.gauge("behave_last_batch_size", "", "Windows in the last inference call");
  hot_.inference_s = &metrics_.histogram("behave_inference_seconds", "One batched inference call");
}

Pipeline::~Pipeline() { stop(); }

void Pipeline::add_sink(Sink* s) { sinks_.push_back(s); }

void Pipeline::start() {
  running_ = true;
  const int n = std::max(1, opt_.workers);
  // Every worker first runs each batch size it can use once: a batch size's first call costs
  // about 11 ms more than the next ones, and more still on a thread that never ran the network
  // (LibTorch's per-shape plans and per-thread buffers); paid here, before the first stream.
  // (The count, its mutex and condition are members: a worker may still be inside notify_all()
  // when start() has returned.)
  const auto t0 = Clock::now();
  for (int i = 0; i < n; ++i)
    workers_.emplace_back([this, i] {
      warm_up();
      {
        std::lock_guard<std::mutex> l(warm_mu_);
        ++warm_;
      }
      warm_cv_.notify_all();
      worker_loop(i);
    });
  {
    std::unique_lock<std::mutex> l(warm_mu_);
    warm_cv_.wait(l, [&] { return warm_ == n; });
  }
  if (source_.window_frames() > 0)
    spdlog::info("pipeline: {} worker(s) ran batches of 1-{} windows once in {:.0f} ms", n, opt_.batch_max,
                 Seconds(Clock::now() - t0).count() * 1000);
#if defined(__GLIBC__)
  malloc_trim(0);  // what the warm-up freed goes back to the system
#endif
  releaser_ = std::thread([this] { release_loop(); });
}

void Pipeline::warm_up() {
  const int T = source_.window_frames();
  if (T <= 0) return;
  const int B = std::max(1, opt_.batch_max);
  std::vector<float> x(static_cast<std::size_t>(B) * T * core::kNumInputs, 0.5f), y(static_cast<std::size_t>(B) * T * core::kNumOutputs);
  std::vector<std::uint64_t> idx(static_cast<std::size_t>(B));
  for (int b = 1; b <= B; ++b) source_.run_windows(x.data(), b, y.data(), idx.data());
}

void Pipeline::stop() {
  if (!running_) return;
  std::vector<StreamPtr> open;
  {
    std::lock_guard<std::mutex> l(mu_);
    open = streams_;
  }
  for (auto& s : open) {
    close(*s, "shutdown");
    std::lock_guard<std::mutex> l(s->mu);
    s->release_now = true;
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    ++release_seq_;
  }
  release_cv_.notify_all();
  // Bounded drain: the workers finish every stream (their tails are short), the release thread
  // sends what waits at once.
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
    ++release_seq_;
  }
  cv_.notify_all();
  release_cv_.notify_all();
  for (auto& w : workers_) w.join();
  workers_.clear();
  if (releaser_.joinable()) releaser_.join();
}

std::string Pipeline::hello_json(const StreamInfo& s, bool active) const {
  core::HelloInfo h;
  h.daemon = opt_.daemon;
  h.model = source_.name();
  h.latency_s = latency_s_ + (s.continuous ? opt_.fill_after_s : 0.0);
  h.stream_id = s.id;
  h.epoch = active ? s.epoch : 0;
  h.active = active;
  h.source = s.source;
  h.sample_rate = s.sample_rate;
  h.role = s.role;
  h.partner = s.partner;
  if (!s.style.empty()) h.extra = "\"style\":" + s.style;
  return core::hello_json(h);
}

std::uint64_t Pipeline::next_epoch(const std::string& id) {
  const auto it = epochs_.find(id);
  std::uint64_t epoch = 1;
  if (it != epochs_.end()) {
    epoch = it->second->second + 1;
    epoch_lru_.erase(it->second);
    epochs_.erase(it);
  }
  epoch_lru_.emplace_front(id, epoch);
  epochs_[id] = epoch_lru_.begin();
  if (epoch_lru_.size() > kRememberedIds) {
    epochs_.erase(epoch_lru_.back().first);
    epoch_lru_.pop_back();
  }
  return epoch;
}

Pipeline::StreamPtr Pipeline::open(const std::string& id, const std::string& source, std::uint32_t rate, bool is_ingest,
                                   std::string& error, const StreamRequest& req) {
  auto s = std::make_shared<Stream>();
  const auto& cc = opt_.conversation;
  std::string role, partner;
  bool publish = true;
  if (cc.enabled) {
    const bool listed = std::find(cc.partner_streams.begin(), cc.partner_streams.end(), id) != cc.partner_streams.end();
    role = !req.role.empty() ? req.role : listed ? "partner" : "agent";
    if (role == "partner") {
      publish = req.publish;
    } else {
      partner = !req.partner.empty() ? req.partner : cc.partner;
      if (partner == id) partner.clear();  // the configuration's partner speaking as an agent
    }
  }
  try {
    if (role == "partner" && !publish) {
      core::StreamOptions fo;
      fo.causal_post = false;
      fo.tap_features = true;
      s->chain = std::make_unique<core::Stream>(features_only_, fo, rate);
    } else {
      core::StreamOptions so = opt_.stream;
      so.tap_features = !role.empty();  // an agent's voice for its modes, a partner's for its agents
      s->chain = std::make_unique<core::Stream>(source_, so, rate);
    }
  } catch (const std::invalid_argument& e) {
    error = "bad_start";
    spdlog::warn("stream {}: {}", id, e.what());
    return nullptr;
  }
  // A previous epoch of the id that its source has closed goes on computing; its frames are
  // released at once (a restart never waits for the clock), and this epoch waits behind it,
  // buffering its audio, so that a restarted stream loses nothing. An epoch still taking audio
  // is a second client on the same id: refused.
  StreamPtr previous;
  {
    std::lock_guard<std::mutex> l(mu_);
    for (const auto& o : streams_)
      if (o->info.id == id && !o->ended) {
        std::lock_guard<std::mutex> ol(o->mu);
        if (!o->closing) {
          error = "stream_busy";
          return nullptr;
        }
        previous = o;  // the latest (streams_ is in opening order)
      }
    s->info = {id, next_epoch(id), source, rate, is_ingest, role, partner, publish};
    s->info.continuous = req.continuous && role == "agent";
    if (s->info.continuous) {
      s->anchor = Clock::now();  // the face lives from the start
      s->extra_latency_s = opt_.fill_after_s;
    }
    if (role == "agent") {
      core::ConversationOptions co;
      co.seed = opt_.conversation_seed;
      co.style = req.style ? *req.style : cc.style;
      s->style = co.style;
      s->info.style = core::style_json(co.style);
      s->conv = std::make_unique<core::ConversationStage>(co);
    }
    if (role == "partner") {
      s->own_track = std::make_shared<PartnerTrack>();
      partners_[id] = s->own_track;
    }
    if (previous) {
      {
        std::lock_guard<std::mutex> ol(previous->mu);
        previous->release_now = true;
      }
      s->held = true;
      s->after = previous.get();
      ++release_seq_;
    }
    streams_.push_back(s);
  }
  if (previous) {
    release_cv_.notify_all();
    spdlog::info("stream {} epoch {} opened ({}, {} Hz); it starts when epoch {} has ended", id, s->info.epoch, source,
                 rate, previous->info.epoch);
  } else {
    const std::string hello = hello_json(s->info, true);
    for (Sink* k : sinks_) k->hello(s->info, hello);
    spdlog::info("stream {} epoch {} opened ({}, {} Hz{}{})", id, s->info.epoch, source, rate, role.empty() ? "" : ", " + role,
                 partner.empty() ? "" : ", partner " + partner);
  }
  metrics_.add("behave_streams_started_total", "source=\"" + source + "\"", 1, "Streams opened");
  return s;
}

void Pipeline::push(Stream& s, const float* mono, std::size_t n) {
  if (n == 0) return;
  {
    std::lock_guard<std::mutex> l(s.mu);
    if (s.closing) return;
    // The daemon's time of audio time 0: now, less the audio this first push carries.
    if (!s.anchor)
      s.anchor = Clock::now() - std::chrono::duration_cast<Clock::duration>(Seconds(static_cast<double>(n) / s.info.sample_rate));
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
    if (!s.anchor) s.anchor = Clock::now();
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

std::size_t Pipeline::active_ingest_streams() const {
  std::lock_guard<std::mutex> l(mu_);
  return static_cast<std::size_t>(std::count_if(streams_.begin(), streams_.end(), [](const StreamPtr& s) { return s->info.is_ingest; }));
}

void Pipeline::worker_loop(int index) {
  std::uint64_t seen = 0;
  bool more = false;  // the last pass left streams to the other workers: look again at once
  Metrics::Cell& my_windows = metrics_.counter("behave_worker_windows_total", "worker=\"" + std::to_string(index) + "\"",
                                               "Windows run through the generator, by pipeline worker");
  std::vector<std::pair<Stream*, std::uint64_t>> windows;
  std::vector<float> xbatch, ybatch;
  std::vector<std::uint64_t> idx;
  const int T = source_.window_frames();
  const std::size_t per_x = static_cast<std::size_t>(T) * core::kNumInputs, per_y = static_cast<std::size_t>(T) * core::kNumOutputs;
  for (;;) {
    std::vector<StreamPtr> snap;
    {
      std::unique_lock<std::mutex> l(mu_);
      if (!more) cv_.wait_for(l, std::chrono::milliseconds(20), [&] { return work_seq_ != seen || !running_; });
      if (!running_) return;
      seen = work_seq_;
      snap = streams_;
    }
    // With several workers, each takes at most its share of the streams per pass, starting at its
    // own place in the list, so that a burst (every stream's window due at once) is computed by
    // all of them in parallel rather than by whichever woke first.
    const std::size_t n_workers = static_cast<std::size_t>(std::max(1, opt_.workers));
    const std::size_t share = n_workers > 1 ? (snap.size() + n_workers - 1) / n_workers : snap.size();
    if (n_workers > 1 && !snap.empty())
      std::rotate(snap.begin(), snap.begin() + std::ptrdiff_t(std::size_t(index) * snap.size() / n_workers % snap.size()), snap.end());
    more = false;
    windows.clear();
    xbatch.clear();
    std::vector<Stream*> mine;
    double cpu_features = 0, cpu_inference = 0, cpu_post = 0, cpu_serialise = 0;
    std::size_t audio_in = 0;  // samples at the streams' own rates, summed as seconds below
    double audio_s = 0;
    double c0 = thread_cpu_s();
    for (auto& sp : snap) {
      if (sp->held) continue;  // waits for its previous epoch's end
      if (mine.size() >= share) {
        more = true;  // only kept if this pass found work (below): no spinning over idle streams
        break;
      }
      bool expected = false;
      if (!sp->busy.compare_exchange_strong(expected, true)) continue;  // another worker has it
      if (sp->input_finished && !sp->chain) {  // computed: it only waits for its release time
        sp->busy = false;
        continue;
      }
      mine.push_back(sp.get());
      try {
        audio_in = 0;
        process(*sp, windows, xbatch, audio_in);
        audio_s += static_cast<double>(audio_in) / sp->info.sample_rate;
      } catch (const std::exception& e) {
        spdlog::error("stream {}: {}", sp->info.id, e.what());
        metrics_.add("behave_stream_errors_total", "source=\"" + sp->info.source + "\"", 1, "Streams failed in the pipeline");
        std::lock_guard<std::mutex> l(sp->mu);
        sp->closing = true;
        sp->reason = "stop";
      }
    }
    double c1 = thread_cpu_s();
    if (audio_s == 0 && windows.empty()) more = false;
    cpu_features = c1 - c0;
    // One call of the source for every window due now, in chunks of batch_max.
    for (std::size_t b0 = 0; b0 < windows.size(); b0 += static_cast<std::size_t>(opt_.batch_max)) {
      const std::size_t nb = std::min(windows.size() - b0, static_cast<std::size_t>(opt_.batch_max));
      ybatch.resize(nb * per_y);
      idx.resize(nb);
      for (std::size_t b = 0; b < nb; ++b) idx[b] = windows[b0 + b].second;
      const auto t0 = Clock::now();
      source_.run_windows(xbatch.data() + b0 * per_x, static_cast<int>(nb), ybatch.data(), idx.data());
      const double dt = Seconds(Clock::now() - t0).count();
      const double c2 = thread_cpu_s();
      cpu_inference += c2 - c1;
      hot_.inference_s->observe(dt);
      hot_.windows->add(static_cast<double>(nb));
      my_windows.add(static_cast<double>(nb));
      hot_.last_batch->set(static_cast<double>(nb));
      for (std::size_t b = 0; b < nb; ++b) windows[b0 + b].first->chain->accept(windows[b0 + b].second, ybatch.data() + b * per_y);
      c1 = thread_cpu_s();
      cpu_post += c1 - c2;
    }
    for (Stream* s : mine) {
      collect(*s);
      s->busy = false;
    }
    cpu_serialise = thread_cpu_s() - c1;
    if (!mine.empty()) {
      hot_.cpu_features->add(cpu_features);
      hot_.cpu_inference->add(cpu_inference);
      hot_.cpu_post->add(cpu_post);
      hot_.cpu_serialise->add(cpu_serialise);
      hot_.audio_s->add(audio_s);
    }
    maybe_trim_heap();
  }
}

void Pipeline::maybe_trim_heap() {
#if defined(__GLIBC__)
  if (opt_.trim_interval_s <= 0 || ended_since_trim_.load() == 0) return;
  std::unique_lock<std::mutex> t(trim_mu_, std::try_to_lock);
  if (!t.owns_lock()) return;  // another worker trims
  const auto now = Clock::now();
  if (active_streams() > 0 && now - last_trim_ < Seconds(opt_.trim_interval_s)) return;
  ended_since_trim_ = 0;
  last_trim_ = now;
  malloc_trim(0);
  const double dt = Seconds(Clock::now() - now).count();
  metrics_.add("behave_heap_trims_total", "", 1, "Free heap pages returned to the system after streams ended");
  metrics_.add("behave_heap_trim_seconds_total", "", dt, "Time spent returning free heap pages");
#endif
}

void Pipeline::process(Stream& s, std::vector<std::pair<Stream*, std::uint64_t>>& windows, std::vector<float>& xbatch,
                       std::size_t& samples) {
  std::vector<float> in;
  bool closing;
  {
    std::lock_guard<std::mutex> l(s.mu);
    // A continuous agent the client sends nothing to: silence up to the clock, less the fill's
    // own delay, so that audio that comes later follows at once.
    if (s.info.continuous && !s.closing && s.anchor) {
      const double behind = Seconds(Clock::now() - *s.anchor).count() - static_cast<double>(s.samples_in) / s.info.sample_rate;
      if (behind > opt_.fill_after_s && s.input.empty()) {
        const auto n = static_cast<std::size_t>((behind - 0.5 * opt_.fill_after_s) * s.info.sample_rate);
        s.input.insert(s.input.end(), n, 0.0f);
        s.samples_in += n;
        s.filled += n;
      }
    }
    in.swap(s.input);
    closing = s.closing;
  }
  samples = in.size();
  if (!in.empty()) s.chain->push_audio(in.data(), in.size());
  if (closing && !s.input_finished) {
    s.chain->finish();  // protocols.md §1.3: floor(n·30/rate) frames, the look-ahead padded with silence
    s.input_finished = true;
  }
  std::uint64_t j = 0;
  while (s.chain->next_window(xbatch, j)) windows.emplace_back(&s, j);
}

void Pipeline::link_partner(Stream& s) {
  std::shared_ptr<PartnerTrack> t;
  {
    std::lock_guard<std::mutex> l(mu_);
    const auto it = partners_.find(s.info.partner);
    if (it != partners_.end()) t = it->second;
  }
  if (t && t != s.ptrack) {  // a partner (or its new epoch) appeared: link it at its next anchor
    s.ptrack = t;
    s.ptrack_linked = false;
    s.ptrack_ended_fed = false;
  }
}

void Pipeline::feed_partner(Stream& s) {
  if (!s.ptrack) return;
  PartnerTrack& t = *s.ptrack;
  std::vector<core::FeatureVec> f;
  bool ended = false;
  {
    std::lock_guard<std::mutex> l(t.mu);
    if (!s.ptrack_linked) {
      std::optional<Clock::time_point> mine;
      {
        std::lock_guard<std::mutex> sl(s.mu);
        mine = s.anchor;
      }
      if (!t.anchor || !mine) return;  // one of them has no audio yet: the partner reads as silence
      // The partner's frame p is the agent's frame k = p − offset: its audio started offset frames earlier.
      const auto offset = static_cast<std::int64_t>(std::llround(Seconds(*mine - *t.anchor).count() * core::kFps));
      s.conv->link_partner(offset, t.base);
      s.ptrack_linked = true;
      s.ptrack_read = t.base;
      spdlog::info("stream {} epoch {}: listens to partner {} (its audio {} frames earlier)", s.info.id, s.info.epoch, s.info.partner,
                   offset);
    }
    if (s.ptrack_read < t.base) s.ptrack_read = t.base;  // fell a minute behind: those frames are gone
    for (std::uint64_t p = s.ptrack_read; p < t.total; ++p) {
      core::FeatureVec v{};
      v[0] = t.v[static_cast<std::size_t>(p - t.base)][0];
      v[1] = t.v[static_cast<std::size_t>(p - t.base)][1];
      f.push_back(v);
    }
    s.ptrack_read = t.total;
    ended = t.ended;
  }
  if (!f.empty()) s.conv->partner_features(f);
  if (ended && !s.ptrack_ended_fed) {
    s.conv->partner_ended();
    s.ptrack_ended_fed = true;
  }
}

// The frames the stream's chain has finished (through the conversation stage for an agent):
// serialised once, handed to the ingest client at once, queued for their release time. A
// partner's voice goes to its track; its neutral frames go nowhere.
void Pipeline::collect(Stream& s) {
  s.fresh.clear();
  s.chain->pull(s.fresh);
  if (s.chain->frames_replaced() != s.replaced) {  // protocols.md §1.3: replaced, logged once, counted
    if (s.replaced == 0) spdlog::warn("stream {}: non-finite source output replaced by the previous frame", s.info.id);
    metrics_.add("behave_nonfinite_frames_total", "", static_cast<double>(s.chain->frames_replaced() - s.replaced),
                 "Source frames replaced because not finite");
    s.replaced = s.chain->frames_replaced();
  }
  std::vector<OutFrame> out;
  bool all = s.input_finished && s.chain->done();
  if (s.own_track) {  // a partner
    s.feats.clear();
    s.chain->pull_features(s.feats);
    std::optional<Clock::time_point> anchor;
    {
      std::lock_guard<std::mutex> l(s.mu);
      anchor = s.anchor;
    }
    std::lock_guard<std::mutex> l(s.own_track->mu);
    PartnerTrack& t = *s.own_track;
    if (anchor && !t.anchor) t.anchor = anchor;
    for (const auto& f : s.feats) t.v.push_back({f[0], f[1]});
    t.total += s.feats.size();
    while (t.v.size() > PartnerTrack::kKeepFrames) {
      t.v.pop_front();
      ++t.base;
    }
    if (all) t.ended = true;
  }
  if (!s.info.publish) {
    s.fresh.clear();
  } else if (s.conv) {
    {
      std::lock_guard<std::mutex> l(s.mu);
      if (s.pending_style) s.conv->set_style(*s.pending_style);
      s.pending_style.reset();
    }
    s.feats.clear();
    s.chain->pull_features(s.feats);
    s.conv->agent_features(s.feats);
    s.conv->source_frames(s.fresh);
    if (!s.info.partner.empty()) {
      link_partner(s);
      feed_partner(s);
    }
    s.cframes.clear();
    s.conv->pull(s.cframes);
    if (s.conv->waiting() > 0) {
      // Frames that wait for the partner's voice go without it shortly before their release time.
      const auto now = Clock::now();
      std::uint64_t last = 0;
      bool force = false;
      {
        std::lock_guard<std::mutex> l(s.mu);
        const auto margin = std::chrono::duration_cast<Clock::duration>(Seconds(opt_.partner_wait_margin_s));
        for (std::uint64_t k = s.conv->next_seq(); k < s.conv->next_seq() + s.conv->waiting(); ++k) {
          if (!s.anchor || s.due(k, latency_s_) - margin > now) break;
          last = k;
          force = true;
        }
      }
      if (force) s.conv->pull_forced(last, s.cframes);
    }
    std::uint64_t missing = 0;
    out.reserve(s.cframes.size());
    for (const auto& c : s.cframes) {
      core::FrameMeta m;
      m.mode = core::mode_name(c.mode);
      if (c.style_changed) m.extra = "\"style\":" + core::style_json(s.conv->style());
      missing += c.partner_missing;
      out.push_back({c.frame, std::make_shared<const std::string>(core::frame_json(c.frame, m)), core::mode_name(c.mode)});
    }
    if (missing) {
      if (s.partner_missing == 0)
        spdlog::warn("stream {}: partner {}'s voice came too late for a frame; read as silence", s.info.id, s.info.partner);
      s.partner_missing += missing;
      metrics_.add("behave_partner_frames_missing_total", "", static_cast<double>(missing),
                   "Agent frames computed without their partner's voice (it came too late), read as silence");
    }
    all = all && s.conv->waiting() == 0;
  } else {
    out.reserve(s.fresh.size());
    for (const auto& f : s.fresh) out.push_back({f, std::make_shared<const std::string>(core::frame_json(f))});
  }
  if (out.empty() && !all) return;
  s.computed += out.size();
  if (s.info.is_ingest) {
    for (const auto& f : out)
      for (Sink* k : sinks_) k->computed(s.info, f);
    if (all) {
      core::EndInfo e;
      e.stream = s.info.id;
      e.epoch = s.info.epoch;
      e.frames = s.computed;
      {
        std::lock_guard<std::mutex> l(s.mu);
        e.duration_s = static_cast<double>(s.samples_in) / s.info.sample_rate;
        e.reason = s.reason;
      }
      const std::string json = core::end_json(e);
      for (Sink* k : sinks_) k->computed_end(s.info, json);
    }
  }
  {
    std::lock_guard<std::mutex> l(s.mu);
    const auto now = Clock::now();
    std::uint64_t late = 0;
    for (auto& f : out) {
      // Computed after its release time (model.md §10): sent at once, counted. The stream's clock
      // stays, so that the latency announced to the frontends holds.
      if (!s.release_now && s.due(f.frame.seq, latency_s_) < now) ++late;
      s.waiting.push_back(std::move(f));
    }
    if (late) {
      s.late += late;
      metrics_.add("behave_frames_late_total", "source=\"" + s.info.source + "\"", static_cast<double>(late),
                   "Frames computed after their release time (sent at once)");
    }
    while (s.waiting.size() > opt_.max_waiting_frames) {
      s.waiting.pop_front();
      ++s.dropped;
      metrics_.add("behave_frames_dropped_total", "output=\"release\"", 1, "Frames dropped");
    }
    if (all) s.computed_all = true;
  }
  if (all) {  // its chain (resampler, features, windows, smoother) is no longer needed
    s.chain.reset();
    s.conv.reset();
    s.ptrack.reset();
    s.fresh = {};
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    ++release_seq_;
  }
  release_cv_.notify_all();
}

void Pipeline::release_loop() {
  // Frames due within this much of now go out together: at most one wake-up per slack for any
  // number of streams, an error far below a frame's 33 ms.
  constexpr auto kSlack = std::chrono::milliseconds(1);
  std::uint64_t seen = 0;
  std::vector<std::pair<Stream*, OutFrame>> due;
  std::vector<Stream*> finished;
  std::vector<StreamPtr> snap;
  // Frames sent in this pass by source kind (a handful: mic, ws, udp, file), found without allocating.
  struct SourceCount {
    std::string source;
    Metrics::Cell* sent;  // behave_frames_total{source}
    double n = 0;
  };
  std::vector<SourceCount> sent_by_source;
  for (;;) {
    {
      std::lock_guard<std::mutex> l(mu_);
      if (!running_) return;
      seen = release_seq_;
      snap = streams_;
    }
    const auto now = Clock::now();
    auto next = now + std::chrono::milliseconds(200);
    due.clear();
    finished.clear();
    for (auto& sp : snap) {
      Stream& s = *sp;
      if (s.ended || s.held) continue;
      std::lock_guard<std::mutex> l(s.mu);
      while (!s.waiting.empty()) {
        const auto t = s.due(s.waiting.front().frame.seq, latency_s_);
        if (!s.release_now && t > now + kSlack) {
          next = std::min(next, t);
          break;
        }
        due.emplace_back(&s, std::move(s.waiting.front()));
        s.waiting.pop_front();
      }
      if (s.waiting.empty() && s.computed_all) finished.push_back(&s);
    }
    const double r0 = due.empty() ? 0 : thread_cpu_s();
    for (auto& [s, f] : due) {
      for (Sink* k : sinks_) k->frame(s->info, f);
      ++s->released;
      auto it = std::find_if(sent_by_source.begin(), sent_by_source.end(), [&](const SourceCount& c) { return c.source == s->info.source; });
      if (it == sent_by_source.end())
        it = sent_by_source.insert(sent_by_source.end(),
                                   {s->info.source, &metrics_.counter("behave_frames_total", "source=\"" + s->info.source + "\"", "Frames sent")});
      it->n += 1;
    }
    if (!due.empty()) hot_.cpu_release->add(thread_cpu_s() - r0);
    for (auto& c : sent_by_source) {
      if (c.n) c.sent->add(c.n);
      c.n = 0;
    }
    for (Stream* s : finished) emit_end(*s);
    std::unique_lock<std::mutex> l(mu_);
    release_cv_.wait_until(l, next, [&] { return release_seq_ != seen || !running_; });
  }
}

std::string Pipeline::set_style(const std::string& id, const nlohmann::json& fields, std::string& reply) {
  StreamPtr s;
  {
    std::lock_guard<std::mutex> l(mu_);
    for (auto it = streams_.rbegin(); it != streams_.rend(); ++it)
      if ((*it)->info.id == id && !(*it)->ended) {
        s = *it;
        break;
      }
  }
  if (!s) {
    reply = "no open stream \"" + id + "\"";
    return "not_found";
  }
  if (s->info.role != "agent") {
    reply = "stream \"" + id + "\" is " + (s->info.role.empty() ? "not a conversation stream (conversation.enabled is false)" : "a partner: it has no face to style");
    return "not_agent";
  }
  std::lock_guard<std::mutex> l(s->mu);
  try {
    s->style = core::style_from_json(fields, s->style, "style", {"type", "stream"});
  } catch (const std::invalid_argument& e) {
    reply = e.what();
    return "bad_style";
  }
  s->pending_style = s->style;
  reply = core::style_json(s->style);
  return "";
}

void Pipeline::emit_end(Stream& s) {
  if (s.ended) return;
  core::EndInfo e;
  e.stream = s.info.id;
  e.epoch = s.info.epoch;
  e.frames = s.released;
  std::uint64_t late = 0, dropped = 0;
  {
    std::lock_guard<std::mutex> l(s.mu);
    e.duration_s = static_cast<double>(s.samples_in) / s.info.sample_rate;
    e.reason = s.reason;
    late = s.late;
    dropped = s.dropped;
  }
  const std::string json = core::end_json(e);
  for (Sink* k : sinks_) k->end(s.info, json);
  spdlog::info("stream {} epoch {} ended ({}): {} frames, {:.2f} s, {} late, {} dropped", s.info.id, s.info.epoch, e.reason,
               e.frames, e.duration_s, late, dropped);
  s.ended = true;
  ++ended_since_trim_;
  StreamPtr next;  // the epoch that waited for this one
  {
    std::lock_guard<std::mutex> l(mu_);
    if (s.own_track) {
      {
        std::lock_guard<std::mutex> tl(s.own_track->mu);
        s.own_track->ended = true;
      }
      const auto it = partners_.find(s.info.id);
      if (it != partners_.end() && it->second == s.own_track) partners_.erase(it);
    }
    std::erase_if(streams_, [&](const StreamPtr& p) { return p.get() == &s; });
    for (const auto& o : streams_)
      if (o->after == &s) {
        o->after = nullptr;
        next = o;
        break;
      }
  }
  if (!next) return;
  const std::string hello = hello_json(next->info, true);
  for (Sink* k : sinks_) k->hello(next->info, hello);
  next->held = false;
  {
    std::lock_guard<std::mutex> l(mu_);
    ++work_seq_;
    ++release_seq_;
  }
  cv_.notify_all();
}

}  // namespace behave::daemon
