// Starts the real behaved for end-to-end tests: writes its configuration, gives it a
// NOTIFY_SOCKET and waits for READY=1 (systemd's readiness protocol, not a sleep), keeps its
// log, sends signals and reaps it with a bounded wait.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <string>

namespace behave::test {

// A free TCP (or UDP) port on 127.0.0.1 at the time of the call.
std::uint16_t free_port(bool udp = false);

class Daemon {
 public:
  // `config_json`: the configuration file's text. Throws std::runtime_error when the daemon
  // does not report ready within timeout_s (the message includes its log).
  Daemon(const std::string& config_json, double timeout_s = 60, const std::string& extra_arg = "");
  ~Daemon();  // SIGKILL if still running
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  void signal(int sig) const;
  // Waits for exit; returns the exit status, or -1 if it had to be killed after timeout_s.
  int wait(double timeout_s = 30);
  std::string log() const;  // its standard error so far
  const std::string& config_path() const { return config_path_; }
  const std::string& dir() const { return dir_; }
  pid_t pid() const { return pid_; }

 private:
  std::string dir_, config_path_, log_path_;
  pid_t pid_ = -1;
  bool reaped_ = false;
};

}  // namespace behave::test
