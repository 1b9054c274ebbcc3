// The CSV recorder (protocols.md §4.2, §5): per stream epoch, <dir>/<stream>-<epoch>.openface.csv
// (OpenFace 2.x, 30 fps) and/or <dir>/<stream>-<epoch>.greta25.csv (Greta's 25 fps CSV), written
// row by row as frames are released, on the recorder's own thread: the pipeline only enqueues.
// Memory is bounded: the queue holds at most kQueueFrames frames (the oldest is dropped and
// counted when the disk falls behind), and the Greta file is written incrementally
// (core::GretaCsvWriter), never held whole.
// Thread safety: hello/frame/end may be called from any thread; stop() from the owner.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "behave/core/behaviour.hpp"
#include "behave/config/daemon_config.hpp"
#include "metrics.hpp"

namespace behave::daemon {

class CsvRecorder {
 public:
  // csv_out: dir (created if missing; std::runtime_error naming csv_out.dir if it cannot be),
  // openface, greta25.
  CsvRecorder(config::CsvOutConfig options, Metrics& metrics);
  static constexpr std::size_t kQueueFrames = 3000;  // 100 s of one stream at 30 fps
  ~CsvRecorder();  // stop()
  CsvRecorder(const CsvRecorder&) = delete;
  CsvRecorder& operator=(const CsvRecorder&) = delete;

  // `modes`: the OpenFace recording gets a last column "mode" (conversation agent streams).
  void hello(const std::string& stream, std::uint64_t epoch, bool modes = false);
  void frame(const std::string& stream, std::uint64_t epoch, const core::BehaviourFrame& f, const char* mode = nullptr);
  void end(const std::string& stream, std::uint64_t epoch);
  // Writes what is queued, closes every file (completing the Greta files), joins the thread.
  void stop();
  std::uint64_t dropped() const { return dropped_.load(); }

 private:
  struct Event {
    enum class Kind { hello, frame, end } kind;
    std::string key;  // <stream>-<epoch>
    core::BehaviourFrame frame;
    bool modes = false;          // hello
    const char* mode = nullptr;  // frame: a core::mode_name() (static storage)
  };
  struct Files;
  void run();
  void handle(const Event& e);
  void check_written(Files& f);
  void push(Event e);

  config::CsvOutConfig opt_;
  Metrics& metrics_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Event> queue_;
  std::size_t queued_frames_ = 0;
  bool quit_ = false;
  std::atomic<std::uint64_t> dropped_{0};
  std::map<std::string, std::unique_ptr<Files>> files_;  // recorder thread only
  std::thread thread_;
};

}  // namespace behave::daemon
