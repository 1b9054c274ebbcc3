// The output thread shared by the Greta ZeroMQ publisher and the VMC sink (internal to net/).
// Frames pushed by the pipeline go out as they come, through a bounded queue that drops its
// oldest frame when full; after `idle_after_s` without frames, neutral frames go out every
// `neutral_period_s`, so that a frontend never freezes on the last pose; an optional task
// (Greta's header) runs every `task_period_s`. A frontend that falls behind gets no burst:
// missed neutral frames and tasks are skipped, not caught up.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

#include "behave/core/channels.hpp"
#include "behave/core/formats.hpp"  // neutral_values

namespace behave::net {

class PacedSender {
 public:
  using Values = std::array<float, core::kNumOutputs>;
  struct Config {
    std::size_t queue_frames = 60;
    double idle_after_s = 1.0;
    double neutral_period_s = 1.0 / 30.0;
    double task_period_s = 0.0;  // 0: no task
  };
  // send(values, is_neutral) and task() run on the sender's thread only.
  using SendFn = std::function<void(const Values&, bool is_neutral)>;
  using TaskFn = std::function<void()>;

  PacedSender(const Config& cfg, SendFn send, TaskFn task = {});  // starts the thread
  ~PacedSender();                                                 // stop()
  PacedSender(const PacedSender&) = delete;
  PacedSender& operator=(const PacedSender&) = delete;

  void push(const Values& v);  // any thread; ignored after stop()
  void stop();                 // idempotent; joins the thread, frames still queued are not sent
  std::uint64_t dropped() const { return dropped_.load(); }

 private:
  void run();
  Config cfg_;
  SendFn send_;
  TaskFn task_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<Values> queue_;
  bool quit_ = false;
  std::atomic<std::uint64_t> dropped_{0};
  std::thread thread_;
};

}  // namespace behave::net
