#include "daemon.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "process.hpp"
#include "wav.hpp"

namespace behave::test {

std::uint16_t free_port(bool udp) {
  const int fd = ::socket(AF_INET, udp ? SOCK_DGRAM : SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

Daemon::Daemon(const std::string& config_json, double timeout_s, const std::string& extra_arg) {
  dir_ = temp_dir("daemon");
  config_path_ = dir_ + "/behaved.json";
  log_path_ = dir_ + "/behaved.log";
  std::ofstream(config_path_) << config_json;
  const std::string notify = dir_ + "/notify.sock";
  const int ns = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un un{};
  un.sun_family = AF_UNIX;
  std::strncpy(un.sun_path, notify.c_str(), sizeof un.sun_path - 1);
  if (::bind(ns, reinterpret_cast<sockaddr*>(&un), sizeof un) != 0) throw std::runtime_error("notify socket: " + notify);
  const std::string bin = bin_path("behaved");
  const pid_t parent = ::getpid();
  pid_ = ::fork();
  if (pid_ == 0) {
    // Dies with the test process, even one that aborts (a sanitizer report, a failed assertion in
    // a destructor-less exit): no daemon or sound server outlives its test.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) _exit(127);
    const int log = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(log, 2);
    ::dup2(log, 1);
    ::setenv("NOTIFY_SOCKET", notify.c_str(), 1);
    // The project's root, so that relative paths (models/, web/) resolve as in the README.
    if (::chdir(BEHAVE_SOURCE_DIR) != 0) _exit(127);
    if (extra_arg.empty())
      ::execl(bin.c_str(), bin.c_str(), "--config", config_path_.c_str(), static_cast<char*>(nullptr));
    else
      ::execl(bin.c_str(), bin.c_str(), "--config", config_path_.c_str(), extra_arg.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  bool ready = false;
  while (!ready && std::chrono::steady_clock::now() < deadline) {
    pollfd p{ns, POLLIN, 0};
    if (::poll(&p, 1, 100) > 0) {
      char buf[512];
      const ssize_t n = ::recv(ns, buf, sizeof buf - 1, 0);
      if (n > 0 && std::string(buf, static_cast<std::size_t>(n)).find("READY=1") != std::string::npos) ready = true;
    }
    int status = 0;
    if (!ready && ::waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      ::close(ns);
      throw std::runtime_error("behaved exited before it was ready (status " + std::to_string(status) + "):\n" + log());
    }
  }
  ::close(ns);
  if (!ready) throw std::runtime_error("behaved was not ready within the timeout:\n" + log());
}

Daemon::~Daemon() {
  if (!reaped_ && pid_ > 0) {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
  }
}

void Daemon::signal(int sig) const {
  if (!reaped_) ::kill(pid_, sig);
}

int Daemon::wait(double timeout_s) {
  if (reaped_) return -1;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  reaped_ = true;
  return -1;
}

std::string Daemon::log() const {
  std::ifstream in(log_path_);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace behave::test
