#include "paced_sender.hpp"

#include <algorithm>
#include <chrono>

namespace behave::net {

namespace {
using Clock = std::chrono::steady_clock;
Clock::duration secs(double s) { return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s)); }
}  // namespace

PacedSender::PacedSender(const Config& cfg, SendFn send, TaskFn task)
    : cfg_(cfg), send_(std::move(send)), task_(std::move(task)) {
  thread_ = std::thread([this] { run(); });
}

PacedSender::~PacedSender() { stop(); }

void PacedSender::push(const Values& v) {
  {
    std::lock_guard lk(m_);
    if (quit_) return;
    if (queue_.size() >= cfg_.queue_frames) {
      queue_.pop_front();
      ++dropped_;
    }
    queue_.push_back(v);
  }
  cv_.notify_one();
}

void PacedSender::stop() {
  {
    std::lock_guard lk(m_);
    quit_ = true;
  }
  cv_.notify_one();
  if (thread_.joinable()) thread_.join();
}

void PacedSender::run() {
  const auto neutral_period = secs(cfg_.neutral_period_s);
  const auto idle_after = secs(cfg_.idle_after_s);
  const bool has_task = task_ && cfg_.task_period_s > 0;
  const auto task_period = secs(has_task ? cfg_.task_period_s : 1.0);
  const Values neutral_values = core::neutral_values();
  auto now = Clock::now();
  auto next_task = has_task ? now + task_period : Clock::time_point::max();
  auto next_neutral = now + idle_after;
  std::deque<Values> batch;
  for (;;) {
    {
      std::unique_lock lk(m_);
      cv_.wait_until(lk, std::min(next_task, next_neutral), [&] { return quit_ || !queue_.empty(); });
      if (quit_) break;
      batch.swap(queue_);
    }
    now = Clock::now();
    for (const auto& v : batch) send_(v, false);
    if (!batch.empty()) next_neutral = now + idle_after;
    batch.clear();
    if (has_task && now >= next_task) {
      task_();
      next_task += task_period;
      if (next_task <= now) next_task = now + task_period;  // fell behind: no burst
    }
    if (now >= next_neutral) {
      send_(neutral_values, true);
      next_neutral += neutral_period;
      if (next_neutral <= now) next_neutral = now + neutral_period;
    }
  }
}

}  // namespace behave::net
