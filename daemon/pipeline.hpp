// The daemon's scheduling of its streams (design.md "Threads"): each stream's whole chain is a
// core::Stream (resampling, features, windows, stitching, causal smoothing and blink: the code
// `behave generate` and `behave rules` run); the pipeline adds what only a live daemon has:
//   - worker threads, and the windows of every stream due at the same moment batched into one
//     call of the behaviour source;
//   - the release clock: one thread that hands frame k of a stream to the sinks at
//     A + (k + 0.5)/30 s + D on the daemon's steady clock, A being the wall time of the stream's
//     audio time 0 (fixed when its first audio arrives) and D the announced latency, so frames
//     leave at an even 30 fps per stream, whether the audio arrives in real time, in bursts or
//     faster than real time. A frame computed after its time is sent at once, counted late, and
//     the stream's clock moves back by that much (so the next ones are even again).
// Each frame is serialised once, when it is computed, for every sink. Ingest streams' frames also
// go to Sink::computed() as soon as they are computed (the client that sends the audio asked for
// them), followed by Sink::computed_end().
//
// Threads: sources call open/push/close from their own threads (push only copies under the
// stream's lock); `workers` threads do all the computing; one release thread calls the sinks'
// hello/frame/end, the workers call computed/computed_end; sinks must only enqueue.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "behave/core/behaviour.hpp"
#include "behave/core/behaviour_source.hpp"
#include "behave/core/conversation.hpp"
#include "behave/core/stream.hpp"
#include "metrics.hpp"

#include <nlohmann/json_fwd.hpp>

namespace behave::daemon {

struct StreamInfo {
  std::string id;
  std::uint64_t epoch = 1;
  std::string source;  // mic, ws, udp, file
  std::uint32_t sample_rate = 16000;
  bool is_ingest = false;
  // Conversation (core/conversation.hpp): "agent" (a face, with modes), "partner" (listened to:
  // no face of its own unless `publish`), or "" with conversation.enabled false.
  std::string role;
  std::string partner;  // an agent's partner stream id, "" = none
  bool publish = true;  // false: its frames go to no sink (a partner)
  std::string style;    // an agent's style at its start (style.hpp JSON), for its hello
  bool continuous = false;
};

// What a source asks of a new stream beyond its id (a WebSocket start's role, partner, style).
struct StreamRequest {
  std::string role;     // "" = "partner" if conversation.partner_streams names the id, else "agent"
  std::string partner;  // "" = conversation.partner
  bool publish = false;  // a partner's own face too
  std::optional<core::Style> style;  // "" = conversation.style
  // An agent whose audio the daemon fills with silence while none comes (its clock starts at
  // open), so that its face listens and idles between utterances.
  bool continuous = false;
};

// A computed frame and its JSON (protocols.md §2.2), serialised once for every sink.
struct OutFrame {
  core::BehaviourFrame frame;
  std::shared_ptr<const std::string> json;
  const char* mode = nullptr;  // agent streams: core::mode_name()
};

class Sink {
 public:
  virtual ~Sink() = default;
  virtual void hello(const StreamInfo& s, const std::string& json) = 0;
  // At the frame's release time.
  virtual void frame(const StreamInfo& s, const OutFrame& f) = 0;
  // After the stream's last frame was released; `json` counts the frames released.
  virtual void end(const StreamInfo& s, const std::string& json) = 0;
  // Ingest streams: each frame as soon as it is computed, then the `end` that counts them.
  virtual void computed(const StreamInfo&, const OutFrame&) {}
  virtual void computed_end(const StreamInfo&, const std::string&) {}
};

struct PipelineOptions {
  core::StreamOptions stream;  // each stream's post-processing (smoothing.*)
  int workers = 1;
  int batch_max = 16;
  // Audio a stream may hold unprocessed; beyond it push() drops the oldest (mic, UDP) — the
  // WebSocket ingest waits instead (buffered_seconds()).
  double max_buffer_s = 10;
  // Computed frames a stream may hold for their release time (audio ingested faster than real
  // time runs ahead of the clock); beyond it the oldest are dropped and counted. 60 s.
  std::size_t max_waiting_frames = 60 * core::kFps;
  // After streams end, free heap pages go back to the system (glibc malloc_trim) at most this
  // often while other streams run, and at once when the last one has ended; 0 = never. Without it
  // the heap keeps its high-water mark, fragmented (docs/reliability.md, soak).
  double trim_interval_s = 10;
  std::string daemon = "behaved/0.1.0";
  core::ConversationConfig conversation;
  std::uint64_t conversation_seed = 1;
  // How long before its release time a frame stops waiting for its partner's voice (then read as
  // silence, counted in behave_partner_frames_missing_total).
  double partner_wait_margin_s = 0.06;
  // A continuous stream's audio is filled with silence once it lags the clock by this much.
  double fill_after_s = 0.25;
};

class Pipeline {
 public:
  struct Stream;
  using StreamPtr = std::shared_ptr<Stream>;
  using Clock = std::chrono::steady_clock;

  // The source (a bundle or the rules teacher) must outlive the pipeline.
  Pipeline(const core::BehaviourSource& source, PipelineOptions options, Metrics& metrics);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  void add_sink(Sink* s);  // before start()
  void start();
  // Closes every stream ("shutdown"), releases their remaining frames at once with their `end`,
  // joins the threads. Bounded (10 s).
  void stop();

  // Opens a stream; nullptr with error = "stream_busy" while the id's stream still takes audio
  // or computes (a stream whose frames are all computed and only wait for their release time is
  // released at once and ended instead: a restart never waits for the clock). Its hello goes to
  // the sinks before open() returns. The epoch counts restarts of the same id.
  StreamPtr open(const std::string& id, const std::string& source, std::uint32_t sample_rate, bool is_ingest,
                 std::string& error, const StreamRequest& request = {});
  // A new style for the agent stream `id` (its open epoch): `fields` is a JSON object of style
  // fields (style.hpp), applied over the stream's current style. Returns "" and the style in
  // effect as JSON in `reply`, or an error code ("not_found", "bad_style") and the message.
  std::string set_style(const std::string& id, const nlohmann::json& fields, std::string& reply);
  // Mono samples at the stream's rate (finite; the sources validate). Never blocks.
  void push(Stream& s, const float* mono, std::size_t n);
  // Seconds of audio received but not yet processed.
  double buffered_seconds(const Stream& s) const;
  // Ends the stream: the remaining audio is processed, the look-ahead padded with silence, every
  // frame released, then `end` with this reason. Idempotent.
  void close(Stream& s, const std::string& reason);
  // True once the stream's `end` went out.
  bool ended(const Stream& s) const;
  const StreamInfo& info(const Stream& s) const;

  // D: the stream's declared latency (core::stream_latency: hop + model look-ahead, or the rules'
  // look-ahead; typical feature look-ahead; smoother delay) + a compute margin.
  double latency_s() const { return latency_s_; }
  // The stages behind D, e.g. "hop 300 ms + model look-ahead 0 ms + features 90 ms + smoother 100 ms + compute 20 ms".
  const std::string& latency_breakdown() const { return latency_breakdown_; }
  std::size_t active_streams() const;
  // Of which network ingest streams (WebSocket, UDP), until their `end` has been published: what a
  // drain waits for.
  std::size_t active_ingest_streams() const;
  std::string hello_json(const StreamInfo& s, bool active) const;

 private:
  void worker_loop(int index);
  void warm_up();  // a worker, before its first pass
  void release_loop();
  // `samples`: the audio it took (at the stream's rate).
  void process(Stream& s, std::vector<std::pair<Stream*, std::uint64_t>>& windows, std::vector<float>& xbatch,
               std::size_t& samples);
  void collect(Stream& s);
  void emit_end(Stream& s);
  void maybe_trim_heap();  // a worker, after its round
  std::uint64_t next_epoch(const std::string& id);  // under mu_
  void link_partner(Stream& s);                      // a worker: the agent's partner track
  void feed_partner(Stream& s);                      // a worker: new partner frames into the agent's stage

 public:
  struct PartnerTrack;
 private:
  core::FeaturesOnlySource features_only_;
  std::unordered_map<std::string, std::shared_ptr<PartnerTrack>> partners_;  // under mu_: by stream id

  const core::BehaviourSource& source_;
  PipelineOptions opt_;
  Metrics& metrics_;
  // The series the workers and the release thread update on every pass, registered once.
  struct HotMetrics {
    Metrics::Cell *cpu_features, *cpu_inference, *cpu_post, *cpu_serialise, *cpu_release, *audio_s, *windows, *last_batch;
    Metrics::Histogram* inference_s;
  } hot_{};
  std::vector<Sink*> sinks_;
  double latency_s_ = 0;
  std::string latency_breakdown_;

  mutable std::mutex mu_;  // streams_, epochs_, work_seq_
  std::condition_variable cv_, release_cv_;
  std::vector<StreamPtr> streams_;
  // The last epoch of each stream id, for the ids most recently opened: at most
  // kRememberedIds; an id forgotten longer ago than that starts again at epoch 1.
  static constexpr std::size_t kRememberedIds = 4096;
  std::list<std::pair<std::string, std::uint64_t>> epoch_lru_;  // most recent first
  std::unordered_map<std::string, std::list<std::pair<std::string, std::uint64_t>>::iterator> epochs_;
  std::vector<std::thread> workers_;
  std::thread releaser_;
  std::atomic<bool> running_{false};
  std::uint64_t work_seq_ = 0;     // bumped on every push/close (under mu_)
  std::uint64_t release_seq_ = 0;  // bumped when frames are queued for release (under mu_)
  std::atomic<std::uint64_t> ended_since_trim_{0};
  std::mutex trim_mu_;  // one trim at a time; last_trim_
  std::mutex warm_mu_;  // warm_: the workers that have warmed up (start() waits for all)
  std::condition_variable warm_cv_;
  int warm_ = 0;
  Clock::time_point last_trim_{};
};

}  // namespace behave::daemon
