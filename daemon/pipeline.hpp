// The daemon's scheduling of its streams (design.md "Threads"): each stream's whole chain is a
// core::Stream (resampling, features, windows, stitching, causal smoothing and blink: the code
// `behave generate` and `behave rules` run); the pipeline adds what only a live daemon has:
// worker threads, the windows of every stream due at the same moment batched into one call of the
// behaviour source, and the release clock, which hands frame t to the sinks when the stream clock
// reaches t + D (D = the announced latency).
//
// Threads: sources call push() from their own threads (it only copies under the stream's lock);
// `workers` threads do all the computing; sinks are called from the workers and must not block
// (the network sinks post to their own I/O threads).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "behave/core/behaviour.hpp"
#include "behave/core/behaviour_source.hpp"
#include "behave/core/stream.hpp"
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
  core::StreamOptions stream;         // each stream's post-processing (smoothing.*)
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

  // The source (a bundle or the rules teacher) must outlive the pipeline.
  Pipeline(const core::BehaviourSource& source, PipelineOptions options, Metrics& metrics);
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

  // D: the stream's declared latency (core::stream_latency: hop + model look-ahead, or the rules'
  // look-ahead; typical feature look-ahead; smoother delay) + a compute margin.
  double latency_s() const { return latency_s_; }
  // The stages behind D, e.g. "hop 300 ms + model look-ahead 0 ms + features 90 ms + smoother 100 ms + compute 20 ms".
  const std::string& latency_breakdown() const { return latency_breakdown_; }
  std::size_t active_streams() const;
  std::string hello_json(const StreamInfo& s, bool active) const;

 private:
  void worker_loop();
  void process(Stream& s, std::vector<std::pair<Stream*, std::uint64_t>>& windows, std::vector<float>& xbatch);
  void collect(Stream& s);
  void release(Stream& s, bool all);
  void emit_end(Stream& s);
  std::uint64_t next_epoch(const std::string& id);  // under mu_

  const core::BehaviourSource& source_;
  PipelineOptions opt_;
  Metrics& metrics_;
  std::vector<Sink*> sinks_;
  double latency_s_ = 0;
  std::string latency_breakdown_;

  mutable std::mutex mu_;  // streams_, epochs_
  std::condition_variable cv_;
  std::vector<StreamPtr> streams_;
  // The last epoch of each stream id, for the ids most recently opened: at most
  // kRememberedIds; an id forgotten longer ago than that starts again at epoch 1.
  static constexpr std::size_t kRememberedIds = 4096;
  std::list<std::pair<std::string, std::uint64_t>> epoch_lru_;  // most recent first
  std::unordered_map<std::string, std::list<std::pair<std::string, std::uint64_t>>::iterator> epochs_;
  std::vector<std::thread> workers_;
  std::atomic<bool> running_{false};
  std::uint64_t work_seq_ = 0;  // bumped on every push/close (under mu_)
};

}  // namespace behave::daemon
