#include "csv_recorder.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include <spdlog/spdlog.h>

#include "behave/core/formats.hpp"

namespace behave::daemon {

namespace fs = std::filesystem;

struct CsvRecorder::Files {
  std::ofstream openface, greta;
  std::string openface_path, greta_path;
  core::GretaCsvWriter greta_rows;
  std::string buf;
  bool failed = false;        // a non-finite frame was reported (once)
  bool write_failed = false;  // a write failed: the files are closed, the rest is not recorded
};

CsvRecorder::CsvRecorder(config::CsvOutConfig options, Metrics& metrics) : opt_(std::move(options)), metrics_(metrics) {
  std::error_code ec;
  fs::create_directories(opt_.dir, ec);
  if (ec) throw std::runtime_error("csv_out.dir " + opt_.dir + ": " + ec.message());
  thread_ = std::thread([this] { run(); });
}

CsvRecorder::~CsvRecorder() { stop(); }

void CsvRecorder::push(Event e) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (quit_) return;
    if (e.kind == Event::Kind::frame) {
      if (queued_frames_ >= kQueueFrames) {  // the disk fell behind: drop the oldest frame
        for (auto it = queue_.begin(); it != queue_.end(); ++it)
          if (it->kind == Event::Kind::frame) {
            queue_.erase(it);
            --queued_frames_;
            break;
          }
        ++dropped_;
        metrics_.add("behave_frames_dropped_total", "output=\"csv\"", 1);
      }
      ++queued_frames_;
    }
    queue_.push_back(std::move(e));
  }
  cv_.notify_one();
}

void CsvRecorder::hello(const std::string& stream, std::uint64_t epoch, bool modes) {
  push({Event::Kind::hello, stream + "-" + std::to_string(epoch), {}, modes});
}

void CsvRecorder::frame(const std::string& stream, std::uint64_t epoch, const core::BehaviourFrame& f, const char* mode) {
  push({Event::Kind::frame, stream + "-" + std::to_string(epoch), f, false, mode});
}

void CsvRecorder::end(const std::string& stream, std::uint64_t epoch) {
  push({Event::Kind::end, stream + "-" + std::to_string(epoch), {}});
}

void CsvRecorder::stop() {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (quit_) return;
    quit_ = true;
  }
  cv_.notify_one();
  if (thread_.joinable()) thread_.join();
}

void CsvRecorder::run() {
  for (;;) {
    Event e;
    {
      std::unique_lock<std::mutex> l(mu_);
      cv_.wait(l, [&] { return quit_ || !queue_.empty(); });
      if (queue_.empty()) break;  // quit, and everything written
      e = std::move(queue_.front());
      queue_.pop_front();
      if (e.kind == Event::Kind::frame) --queued_frames_;
    }
    handle(e);
  }
  std::vector<std::string> open;  // streams still open at stop(): complete their files
  for (const auto& [key, f] : files_) open.push_back(key);
  for (const auto& key : open) handle({Event::Kind::end, key, {}});
}

// A write that failed (a full disk, RLIMIT_FSIZE, an I/O error): named once with the file and the
// system's reason, counted, and this stream's files are closed; the stream itself goes on, and
// the next stream tries again.
void CsvRecorder::check_written(Files& f) {
  const bool of_bad = f.openface.is_open() && !f.openface;
  const bool gr_bad = f.greta.is_open() && !f.greta;
  if (!of_bad && !gr_bad) return;
  const int err = errno;
  const std::string& path = of_bad ? f.openface_path : f.greta_path;
  spdlog::error("csv_out: {}: write failed ({}); recording of this stream stopped, the stream goes on", path,
                err ? std::strerror(err) : "unknown error");
  metrics_.add("behave_csv_write_errors_total", "", 1, "CSV recordings stopped by a write error");
  f.write_failed = true;
  f.openface.close();
  f.greta.close();
}

void CsvRecorder::handle(const Event& e) {
  switch (e.kind) {
    case Event::Kind::hello: {
      auto f = std::make_unique<Files>();
      const std::string base = (fs::path(opt_.dir) / e.key).string();
      if (opt_.openface) {
        f->openface_path = base + ".openface.csv";
        f->openface.open(f->openface_path, std::ios::binary | std::ios::trunc);
        f->openface << core::openface_columns() << (e.modes ? ",mode\n" : "\n");
        if (!f->openface) spdlog::warn("csv_out: {}: cannot write", f->openface_path);
      }
      if (opt_.greta25) {
        f->greta_path = base + ".greta25.csv";
        f->greta.open(f->greta_path, std::ios::binary | std::ios::trunc);
        f->greta << core::greta_csv_columns() << '\n';
        if (!f->greta) spdlog::warn("csv_out: {}: cannot write", f->greta_path);
      }
      files_[e.key] = std::move(f);
      break;
    }
    case Event::Kind::frame: {
      const auto it = files_.find(e.key);
      if (it == files_.end()) return;
      Files& f = *it->second;
      if (f.write_failed) return;
      try {
        if (f.openface.is_open()) {
          if (e.mode) {
            std::string row = core::openface_csv_row(e.frame);
            row.back() = ',';
            f.openface << row << e.mode << '\n';
          } else {
            f.openface << core::openface_csv_row(e.frame);
          }
        }
        if (f.greta.is_open()) {
          f.buf.clear();
          f.greta_rows.push(e.frame, f.buf);
          f.greta << f.buf;
        }
      } catch (const std::invalid_argument& err) {  // a non-finite frame (the pipeline replaces them)
        if (!f.failed) spdlog::warn("csv_out: {}: {}", e.key, err.what());
        f.failed = true;
      }
      check_written(f);
      break;
    }
    case Event::Kind::end: {
      const auto it = files_.find(e.key);
      if (it == files_.end()) return;
      Files& f = *it->second;
      if (f.write_failed) {
        files_.erase(it);
        break;
      }
      if (f.greta.is_open()) {
        f.buf.clear();
        f.greta_rows.finish(f.buf);
        f.greta << f.buf;
        f.greta.close();
        if (!f.greta) spdlog::warn("csv_out: {}: write failed", f.greta_path);
      }
      if (f.openface.is_open()) {
        f.openface.close();
        if (!f.openface) spdlog::warn("csv_out: {}: write failed", f.openface_path);
      }
      files_.erase(it);
      break;
    }
  }
}

}  // namespace behave::daemon
