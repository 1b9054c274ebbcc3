// The daemon's streaming pipeline (design.md "Data flow", model.md §10): per stream, audio at
// the client rate → resampler → features → 120-frame windows every hop → the generator (the
// windows of every stream due at the same moment batched into one inference) → stitching →
// causal smoothing and blink → frames stamped with audio time and a sequence number, released
// to the sinks when the stream clock reaches t + D (D = the announced latency).
// The rule-based teacher ("model": "rules") replaces the windows and the generator.
//
// Threads: sources call push() from their own threads (it only copies under the stream's lock);
// `workers` threads do all the computing; sinks are called from the workers and must not block
// (the network sinks post to their own I/O threads).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "behave/core/formats.hpp"
#include "behave/core/generate.hpp"
#include "behave/core/model.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/rules.hpp"
#include "metrics.hpp"

namespace behave::daemon {

struct StreamInfo {
  std::string id;
  std::uint64_t epoch = 1;
  std::string source;  // mic, ws, udp, file
  std::uint32_t sample_rate = 16000;
  bool is_ingest = false;
};

class Sink {
 public:
  virtual ~Sink() = default;
  virtual void hello(const StreamInfo& s, const std::string& json) = 0;
  virtual void frame(const StreamInfo& s, const core::BehaviourFrame& f, const std::shared_ptr<const std::string>& json) = 0;
  virtual void end(const StreamInfo& s, const std::string& json) = 0;
};

struct PipelineOptions {
  std::string model_name = "rules";   // hello.model (≤ 64 chars)
  core::StitchOptions stitch;         // hop, look-ahead, weights, inference mode and seed
  bool smoothing = true;
  core::CausalSmoothing smooth = core::CausalSmoothing::defaults();
  core::RulesOptions rules;           // used when the model is null
  int workers = 1;
  int batch_max = 16;
  // Audio a stream may hold unprocessed; beyond it push() drops the oldest (mic, UDP) — the
  // WebSocket ingest waits instead (buffered_seconds()).
  double max_buffer_s = 10;
  std::string daemon = "behaved/0.1.0";
};

class Pipeline {
 public:
  struct Stream;
  using StreamPtr = std::shared_ptr<Stream>;

  // model == nullptr: the rule-based teacher. The model must outlive the pipeline.
  Pipeline(const core::Model* model, PipelineOptions options, Metrics& metrics);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  void add_sink(Sink* s);  // before start()
  void start();
  // Closes every stream ("shutdown"), emits their remaining frames and `end`, joins the workers.
  void stop();

  // Opens a stream; nullptr with error = "stream_busy" if the id is open. Its hello goes to the
  // sinks before open() returns. The epoch counts restarts of the same id.
  StreamPtr open(const std::string& id, const std::string& source, std::uint32_t sample_rate, bool is_ingest,
                 std::string& error);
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

  // D: hop + model look-ahead + typical feature look-ahead + smoother delay + a compute margin.
  double latency_s() const { return latency_s_; }
  // The stages behind D, e.g. "hop 300 ms + model look-ahead 0 ms + features 90 ms + smoother 100 ms + compute 20 ms".
  const std::string& latency_breakdown() const { return latency_breakdown_; }
  std::size_t active_streams() const;
  std::string hello_json(const StreamInfo& s, bool active) const;

 private:
  void worker_loop();
  bool process(Stream& s, std::vector<std::pair<Stream*, std::uint64_t>>& windows, std::vector<float>& xbatch);
  void finish_frames(Stream& s, const std::vector<std::pair<std::uint64_t, core::BehaviourVec>>& raw);
  void release(Stream& s, bool all);
  void emit_end(Stream& s);

  const core::Model* model_;
  PipelineOptions opt_;
  Metrics& metrics_;
  std::vector<Sink*> sinks_;
  double latency_s_ = 0;
  std::string latency_breakdown_;
  int smoother_delay_ = 0;

  mutable std::mutex mu_;  // streams_, epochs_
  std::condition_variable cv_;
  std::vector<StreamPtr> streams_;
  std::vector<std::pair<std::string, std::uint64_t>> epochs_;
  std::vector<std::thread> workers_;
  std::atomic<bool> running_{false};
  std::uint64_t work_seq_ = 0;  // bumped on every push/close (under mu_)
};

}  // namespace behave::daemon
