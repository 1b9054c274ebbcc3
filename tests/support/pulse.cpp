#include "pulse.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace behave::test {

namespace fs = std::filesystem;

namespace {

bool on_path(const char* program) {
  const char* path = std::getenv("PATH");
  std::stringstream ss(path ? path : "/usr/bin:/bin");
  for (std::string d; std::getline(ss, d, ':');)
    if (!d.empty() && ::access((d + "/" + program).c_str(), X_OK) == 0) return true;
  return false;
}

void reap(pid_t& pid, int sig) {
  if (pid <= 0) return;
  ::kill(-pid, sig);  // its process group: pacat under the loop's shell as well
  ::kill(pid, sig);
  int st = 0;
  for (int i = 0; i < 200 && ::waitpid(pid, &st, WNOHANG) == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (::waitpid(pid, &st, WNOHANG) == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &st, 0);
  }
  pid = -1;
}

}  // namespace

bool PulseServer::installed() { return on_path("pulseaudio") && on_path("pactl") && on_path("pacat"); }

PulseServer::PulseServer(int sample_rate) : rate_(sample_rate) {
  if (!installed()) throw std::runtime_error("pulseaudio, pactl or pacat is missing: run scripts/setup.sh");
  char tmpl[] = "/tmp/behave-pulse-XXXXXX";
  if (!::mkdtemp(tmpl)) throw std::runtime_error("mkdtemp failed");
  dir_ = tmpl;
  std::ofstream(dir_ + "/default.pa") << "load-module module-native-protocol-unix auth-anonymous=1 socket=" << dir_
                                      << "/native\n"
                                      << "load-module module-null-sink sink_name=virtmic rate=" << rate_
                                      << " channels=1\n"
                                      << "set-default-sink virtmic\n"
                                      << "set-default-source virtmic.monitor\n";
  std::ofstream(dir_ + "/client.conf") << "autospawn = no\n";
  ::setenv("PULSE_SERVER", ("unix:" + dir_ + "/native").c_str(), 1);
  ::setenv("PULSE_CLIENTCONFIG", (dir_ + "/client.conf").c_str(), 1);
  start();
}

PulseServer::~PulseServer() {
  reap(player_, SIGTERM);
  if (pid_ > 0) ::kill(pid_, SIGCONT);
  reap(pid_, SIGTERM);
  std::error_code ec;
  fs::remove_all(dir_, ec);
}

void PulseServer::start() {
  if (pid_ > 0) return;
  const pid_t parent = ::getpid();
  pid_ = ::fork();
  if (pid_ == 0) {
    // Dies with the test process, even one that aborts (a sanitizer report, a failed assertion in
    // a destructor-less exit): no daemon or sound server outlives its test.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) _exit(127);
    ::setpgid(0, 0);
    const std::string log = dir_ + "/pulse.log";
    FILE* f = std::freopen(log.c_str(), "a", stderr);
    (void)f;
    ::setenv("HOME", dir_.c_str(), 1);
    ::setenv("XDG_RUNTIME_DIR", dir_.c_str(), 1);
    ::setenv("PULSE_RUNTIME_PATH", dir_.c_str(), 1);
    const std::string script = dir_ + "/default.pa";
    ::execlp("pulseaudio", "pulseaudio", "-n", "-F", script.c_str(), "--daemonize=no", "--exit-idle-time=-1",
             "--disable-shm=yes", "--log-target=stderr", "--log-level=notice", static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline) {
    if (pactl("info").find("Default Source: virtmic.monitor") != std::string::npos) {
      feed();
      return;
    }
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      pid_ = -1;
      throw std::runtime_error("pulseaudio exited (status " + std::to_string(st) + "):\n" + log());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  throw std::runtime_error("pulseaudio not reachable within 10 s:\n" + log());
}

void PulseServer::kill() {
  reap(player_, SIGKILL);  // the playback comes back with start()
  if (pid_ > 0) ::kill(pid_, SIGCONT);
  reap(pid_, SIGKILL);
}

void PulseServer::play(const std::string& wav) {
  wav_ = wav;
  feed();
}

void PulseServer::stop_playing() {
  wav_.clear();
  feed();
}

void PulseServer::feed() {
  reap(player_, SIGTERM);
  if (pid_ <= 0) return;
  const pid_t parent = ::getpid();
  player_ = ::fork();
  if (player_ == 0) {
    // Dies with the test process, even one that aborts (a sanitizer report, a failed assertion in
    // a destructor-less exit): no daemon or sound server outlives its test.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) _exit(127);
    ::setpgid(0, 0);
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) ::dup2(null, 2);
    // Looped (pacat plays a file once); zeros at the sink's pace when there is no file. With 20 ms
    // of latency, as a sound card's periods: with pacat's default (2 s) the null sink renders in
    // 2 s blocks, and a capture that opens waits up to a block (measured: 0.85-1.9 s) for audio.
    const std::string cmd =
        wav_.empty()
            ? "exec pacat --playback --latency-msec=20 -d virtmic --raw --format=s16le --rate=16000 --channels=1 /dev/zero"
            : "while :; do pacat --playback --latency-msec=20 -d virtmic --file-format=wav '" + wav_ + "' || exit 1; done";
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
}

void PulseServer::freeze(bool on) {
  if (pid_ > 0) ::kill(pid_, on ? SIGSTOP : SIGCONT);
}

double PulseServer::wait_for_audio(double timeout_s) const {
  const auto t0 = std::chrono::steady_clock::now();
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return -1;
  const pid_t parent = ::getpid();
  pid_t pid = ::fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) _exit(127);
    ::setpgid(0, 0);
    ::dup2(fds[1], 1);
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) ::dup2(null, 2);
    ::execlp("parec", "parec", "-d", "virtmic.monitor", "--raw", "--format=s16le", "--rate=16000", "--channels=1",
             static_cast<char*>(nullptr));
    _exit(127);
  }
  ::close(fds[1]);
  double got = -1;
  for (;;) {
    const double left = timeout_s - std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (pid < 0 || left <= 0) break;
    pollfd p{fds[0], POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left * 1000) + 1) <= 0) break;
    char b[64];
    if (::read(fds[0], b, sizeof b) <= 0) break;  // parec failed: no audio
    got = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    break;
  }
  ::close(fds[0]);
  reap(pid, SIGKILL);
  return got;
}

std::string PulseServer::pactl(const std::string& args) const {
  std::string out;
  FILE* p = ::popen(("pactl " + args + " 2>&1").c_str(), "r");
  if (!p) return out;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  ::pclose(p);
  return out;
}

std::string PulseServer::log() const {
  std::ifstream in(dir_ + "/pulse.log");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace behave::test
