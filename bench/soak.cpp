// Soak and churn driver for a running behaved (issue 14, item 5; scripts/soak.sh runs it).
//
// Phases, in order (each one's name is the `phase` column of the CSV):
//   warmup  a few short utterances and churn cycles, so that what the daemon allocates lazily
//           (first stream, first subscriber, thread pools) exists before the baseline;
//   idle0   the baseline, at idle (no stream, no WebSocket client);
//   audio   AUDIO_HOURS of speech over /v1/ingest by STREAMS parallel streams, each as fast as
//           the daemon takes it (TCP backpressure), utterances of about UTTERANCE_S seconds,
//           UTTERANCES_PER_CONN utterances per connection, then a new connection;
//           every utterance of n samples must give exactly floor(n·30/16000) `frame`s, seq
//           0, 1, …, and an `end` (reason "stop") whose `frames` is that count;
//   idle1   at idle again (every stream released and ended, no client);
//   churn   CYCLES connect/disconnect cycles from CHURN_THREADS threads: subscribers
//           (/v1/frames, ?stream=auto, ?stream=<a recent churn stream>, ?stream=<an id never
//           used>; read the hello; close, or drop the TCP connection without a close frame) and
//           ingest clients (start, 0.2 s of audio, stop, the 6 frames and the end, close; or
//           start + audio then a dropped connection; or a reset in the middle of a message);
//   idle2   at idle again.
// Every SAMPLE_S seconds (and at every phase boundary) the daemon's VmRSS, open fds and threads
// go to the CSV (elapsed_s,phase,rss_mb,fds,threads,audio_hours_done,cycles_done; the last two
// cumulative over the run), a progress line to stdout; at the end an SVG plot of the three series
// and the summary.
//
// Verdict (exit 1 if any goal fails, 2 on bad arguments):
//   - frames: every utterance's frames accounted for (count, seq, end.frames, end.reason,
//     end.duration_s), no stuck or failed utterance, and the requested audio all ingested;
//   - churn: failed cycles <= --max-churn-failures (default 0);
//   - RSS, per load phase (audio, churn), over the phase's wall time T (first to last sample):
//     warm-up = the first max(--warmup-pct (10) % of T, W) seconds, W = 2 x UTTERANCE_S for the
//     audio (every utterance stays alive in the daemon until its last frame is released on the
//     real-time clock, so the number of live streams only levels off after about one utterance's
//     duration) and 2 s for the churn; reference = the median RSS of the samples in the next
//     max(10 % of T, SAMPLE_S) seconds (if there is none, the first sample after the warm-up);
//     growth = (the phase's last sample − reference) / reference must be <= --rss-growth-pct (5).
//     A phase too short for this (no sample after the warm-up but its last) is reported as not
//     evaluated, which does not fail the run. Also printed, not judged: the least-squares RSS
//     trend over the phase's second half (MB per audio hour, per 10000 cycles);
//   - release path: with utterances of at most 60 s, no frame dropped on the release path
//     (behave_frames_dropped_total{output="release"}: the daemon holds up to 60 s of computed
//     frames for their 30 fps release; a longer utterance ingested faster than real time
//     overflows it by design, which is then only reported);
//   - fds and threads: the idle sample after each phase must not exceed the idle sample before
//     it (idle1 vs idle0 for audio, idle2 vs idle1 for churn); the daemon is given up to
//     --idle-timeout-s to end its streams and close its clients and then up to 20 s to come back
//     down before the idle sample is taken.
// Bounded everywhere: every connect, read and write has a timeout; an utterance that gets no
// message for --stall-s, or exceeds 120 s + 3 x its duration, is a failure; a phase that makes
// no progress for 2 x --stall-s is aborted (a failure).
//
// Usage: soak --port HTTP_PORT --pid DAEMON_PID [options]   (--help lists them)
#include <dirent.h>
#include <signal.h>
#include <sys/types.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/features/audio.hpp"
#include "ws_client.hpp"

using Clock = std::chrono::steady_clock;
using nlohmann::json;
using behave::test::WsClient;

namespace {

constexpr int kRate = 16000;
constexpr int kFps = 30;
constexpr std::size_t kChunk = 1600;  // 100 ms per binary message (protocols.md §2.3: 20-100 ms)

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// ---- options -------------------------------------------------------------------------------

struct Options {
  int port = 0;
  int pid = 0;
  double audio_hours = 24;
  long long cycles = 100000;
  int streams = 64;
  double sample_s = 10;
  double utterance_s = 30;
  int utts_per_conn = 6;
  int churn_threads = 4;
  long long max_churn_failures = 0;
  double rss_growth_pct = 5;
  double warmup_pct = 10;
  double idle_timeout_s = 180;
  double stall_s = 60;
  bool warmup = true;
  std::string out = "build/soak/series.csv";
  std::string svg;  // default: out with .svg
};

const char* kUsage =
    "usage: soak --port HTTP_PORT --pid DAEMON_PID [options]\n"
    "Soak and churn driver for a running behaved (scripts/soak.sh starts one and runs this).\n"
    "  --audio-hours H        hours of speech ingested over /v1/ingest (default 24; 0 skips the phase)\n"
    "  --cycles N             connect/disconnect cycles (default 100000; 0 skips the phase)\n"
    "  --streams P            parallel ingest streams (default 64)\n"
    "  --sample-s S           seconds between RSS/fd/thread samples (default 10)\n"
    "  --utterance-s S        audio per utterance, seconds (default 30; above 60 s the daemon's\n"
    "                         release buffer overflows when the ingest runs ahead of real time)\n"
    "  --utterances-per-conn N  utterances on one connection before reconnecting (default 6)\n"
    "  --churn-threads N      parallel churn threads (default 4)\n"
    "  --max-churn-failures N failed cycles allowed (default 0)\n"
    "  --rss-growth-pct X     allowed RSS growth after warm-up, percent (default 5)\n"
    "  --warmup-pct X         a load phase's warm-up, percent of its duration (default 10)\n"
    "  --idle-timeout-s S     wait for the daemon to become idle between phases (default 180)\n"
    "  --stall-s S            an utterance without any message for S seconds is stuck (default 60)\n"
    "  --no-warmup            skip the warm-up phase\n"
    "  --out FILE             CSV series (default build/soak/series.csv)\n"
    "  --svg FILE             SVG plot (default: the CSV path with .svg)\n";

[[noreturn]] void usage_error(const std::string& msg) {
  std::fprintf(stderr, "soak: %s\n%s", msg.c_str(), kUsage);
  std::exit(2);
}

long long parse_int(const std::string& flag, const char* s, long long lo, long long hi) {
  long long v = 0;
  const char* end = s + std::strlen(s);
  const auto r = std::from_chars(s, end, v);
  if (r.ec != std::errc() || r.ptr != end || v < lo || v > hi)
    usage_error(flag + ": expected an integer " + std::to_string(lo) + ".." + std::to_string(hi) + ", got '" + s + "'");
  return v;
}

double parse_num(const std::string& flag, const char* s, double lo, double hi) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s, &end);
  if (*s == '\0' || end == nullptr || *end != '\0' || errno != 0 || !std::isfinite(v) || v < lo || v > hi) {
    char b[160];
    std::snprintf(b, sizeof b, ": expected a number %g..%g, got '", lo, hi);
    usage_error(flag + b + s + "'");
  }
  return v;
}

Options parse_args(int argc, char** argv) {
  Options o;
  bool have_port = false, have_pid = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    }
    if (a == "--no-warmup") {
      o.warmup = false;
      continue;
    }
    if (a.rfind("--", 0) != 0) usage_error("unexpected argument '" + a + "'");
    if (i + 1 >= argc) usage_error(a + ": missing value");
    const char* v = argv[++i];
    if (a == "--port") o.port = static_cast<int>(parse_int(a, v, 1, 65535)), have_port = true;
    else if (a == "--pid") o.pid = static_cast<int>(parse_int(a, v, 1, 1 << 30)), have_pid = true;
    else if (a == "--audio-hours") o.audio_hours = parse_num(a, v, 0, 10000);
    else if (a == "--cycles") o.cycles = parse_int(a, v, 0, 100000000);
    else if (a == "--streams") o.streams = static_cast<int>(parse_int(a, v, 1, 1000));
    else if (a == "--sample-s") o.sample_s = parse_num(a, v, 0.2, 3600);
    else if (a == "--utterance-s") o.utterance_s = parse_num(a, v, 2, 3600);
    else if (a == "--utterances-per-conn") o.utts_per_conn = static_cast<int>(parse_int(a, v, 1, 1000000));
    else if (a == "--churn-threads") o.churn_threads = static_cast<int>(parse_int(a, v, 1, 64));
    else if (a == "--max-churn-failures") o.max_churn_failures = parse_int(a, v, 0, 100000000);
    else if (a == "--rss-growth-pct") o.rss_growth_pct = parse_num(a, v, 0, 1000);
    else if (a == "--warmup-pct") o.warmup_pct = parse_num(a, v, 0, 80);
    else if (a == "--idle-timeout-s") o.idle_timeout_s = parse_num(a, v, 1, 3600);
    else if (a == "--stall-s") o.stall_s = parse_num(a, v, 1, 3600);
    else if (a == "--out") o.out = v;
    else if (a == "--svg") o.svg = v;
    else usage_error("unknown option '" + a + "'");
  }
  if (!have_port) usage_error("--port is required");
  if (!have_pid) usage_error("--pid is required");
  if (o.audio_hours > 0 && o.audio_hours * 3600 / o.streams < 1.0)
    usage_error("--audio-hours " + std::to_string(o.audio_hours) + " is less than 1 s of audio per stream for " +
                std::to_string(o.streams) + " streams");
  if (o.out.empty()) usage_error("--out: empty path");
  if (o.svg.empty()) {
    const std::filesystem::path p(o.out);
    o.svg = (p.parent_path() / (p.stem().string() + ".svg")).string();
  }
  if (::kill(o.pid, 0) != 0) usage_error("--pid " + std::to_string(o.pid) + ": no such process");
  return o;
}

// ---- the daemon's process ------------------------------------------------------------------

struct ProcStat {
  bool alive = false;
  double rss_mb = 0;
  int threads = 0;
  int fds = 0;
};

ProcStat proc_stat(int pid) {
  ProcStat s;
  const std::string dir = "/proc/" + std::to_string(pid);
  std::ifstream in(dir + "/status");
  if (!in) return s;
  bool zombie = false;
  for (std::string l; std::getline(in, l);) {
    if (l.rfind("VmRSS:", 0) == 0) s.rss_mb = std::stod(l.substr(6)) / 1024.0;
    else if (l.rfind("Threads:", 0) == 0) s.threads = std::stoi(l.substr(8));
    else if (l.rfind("State:", 0) == 0) zombie = l.find('Z') != std::string::npos || l.find('X') != std::string::npos;
  }
  if (zombie) return s;
  if (DIR* d = ::opendir((dir + "/fd").c_str())) {
    while (const dirent* e = ::readdir(d))
      if (e->d_name[0] != '.') ++s.fds;
    ::closedir(d);
  } else {
    return s;
  }
  s.alive = true;
  return s;
}

// Sum of a Prometheus metric's samples (every label set) in /metrics text.
double metric_sum(const std::string& text, const std::string& name) {
  double sum = 0;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) {
    if (l.empty() || l[0] == '#' || l.rfind(name, 0) != 0 || l.size() <= name.size()) continue;
    if (l[name.size()] != ' ' && l[name.size()] != '{') continue;
    const auto sp = l.rfind(' ');
    if (sp == std::string::npos) continue;
    sum += std::strtod(l.c_str() + sp + 1, nullptr);
  }
  return sum;
}

// ---- shared state --------------------------------------------------------------------------

std::atomic<bool> g_abort{false};       // a fatal problem (daemon gone, phase stuck): stop everything
std::atomic<bool> g_phase_stop{false};  // the current phase is over (aborted): stop its work

std::mutex g_log_mu;
std::atomic<long long> g_logged{0};
constexpr long long kMaxLogged = 40;

void note_failure(const std::string& what) {
  const long long n = g_logged.fetch_add(1);
  std::lock_guard<std::mutex> l(g_log_mu);
  if (n < kMaxLogged) std::fprintf(stderr, "soak: FAILURE: %s\n", what.c_str());
  else if (n == kMaxLogged) std::fprintf(stderr, "soak: (further failures are counted, not printed)\n");
}

// Progress counters of the running phase (reset at each phase).
struct Progress {
  std::atomic<std::uint64_t> frames_rx{0};  // frames received by ingest clients (audio progress)
  std::atomic<std::uint64_t> cycles{0};     // churn cycles done
  std::atomic<std::uint64_t> utts_ok{0}, utts_bad{0};
};
Progress g_prog;
// What the phases before the running one did (the CSV's columns are cumulative over the run).
std::atomic<std::uint64_t> g_base_frames{0}, g_base_cycles{0};

struct Sample {
  double t = 0;
  std::string phase;
  double rss_mb = 0;
  int fds = 0, threads = 0;
  double audio_h = 0;           // this phase's audio computed (frames/30), hours
  std::uint64_t cycles = 0;     // this phase's cycles done
  double run_audio_h = 0;       // the same since the start of the run (the CSV's columns)
  std::uint64_t run_cycles = 0;
};

class Recorder {
 public:
  Recorder(const Options& o, Clock::time_point t0) : o_(o), t0_(t0) {
    std::filesystem::create_directories(std::filesystem::path(o.out).parent_path().empty()
                                            ? std::filesystem::path(".")
                                            : std::filesystem::path(o.out).parent_path());
    csv_.open(o.out);
    if (!csv_) {
      std::fprintf(stderr, "soak: cannot write %s\n", o.out.c_str());
      std::exit(2);
    }
    csv_ << "elapsed_s,phase,rss_mb,fds,threads,audio_hours_done,cycles_done\n";
    csv_.flush();
  }

  void set_phase(const std::string& p, double audio_target_h, std::uint64_t cycles_target) {
    std::lock_guard<std::mutex> l(mu_);
    phase_ = p;
    audio_target_h_ = audio_target_h;
    cycles_target_ = cycles_target;
  }

  // Takes and records a sample now; false if the daemon is gone.
  bool sample(bool print = true, const ProcStat* given = nullptr) {
    const ProcStat st = given ? *given : proc_stat(o_.pid);
    std::lock_guard<std::mutex> l(mu_);
    if (!st.alive) {
      std::printf("[%7.1f s] %-7s the daemon (pid %d) is gone\n", elapsed(), phase_.c_str(), o_.pid);
      std::fflush(stdout);
      return false;
    }
    Sample s;
    s.t = elapsed();
    s.phase = phase_;
    s.rss_mb = st.rss_mb;
    s.fds = st.fds;
    s.threads = st.threads;
    s.audio_h = static_cast<double>(g_prog.frames_rx.load()) / kFps / 3600.0;
    s.cycles = g_prog.cycles.load();
    s.run_audio_h = static_cast<double>(g_base_frames.load() + g_prog.frames_rx.load()) / kFps / 3600.0;
    s.run_cycles = g_base_cycles.load() + s.cycles;
    samples_.push_back(s);
    char row[256];
    std::snprintf(row, sizeof row, "%.1f,%s,%.2f,%d,%d,%.5f,%llu\n", s.t, s.phase.c_str(), s.rss_mb, s.fds, s.threads,
                  s.run_audio_h, static_cast<unsigned long long>(s.run_cycles));
    csv_ << row;
    csv_.flush();
    if (print) {
      std::printf("[%7.1f s] %-7s RSS %7.1f MB  fds %4d  threads %3d", s.t, s.phase.c_str(), s.rss_mb, s.fds, s.threads);
      if (audio_target_h_ > 0)
        std::printf("  audio %.3f/%.3f h (%3.0f %%)  utterances %llu ok %llu failed", s.audio_h, audio_target_h_,
                    100 * s.audio_h / audio_target_h_, static_cast<unsigned long long>(g_prog.utts_ok.load()),
                    static_cast<unsigned long long>(g_prog.utts_bad.load()));
      if (cycles_target_ > 0)
        std::printf("  cycles %llu/%llu", static_cast<unsigned long long>(s.cycles),
                    static_cast<unsigned long long>(cycles_target_));
      std::printf("\n");
      std::fflush(stdout);
    }
    return true;
  }

  double elapsed() const { return std::chrono::duration<double>(Clock::now() - t0_).count(); }
  std::vector<Sample> samples() const {
    std::lock_guard<std::mutex> l(mu_);
    return samples_;
  }

 private:
  const Options& o_;
  Clock::time_point t0_;
  mutable std::mutex mu_;
  std::ofstream csv_;
  std::string phase_ = "start";
  double audio_target_h_ = 0;
  std::uint64_t cycles_target_ = 0;
  std::vector<Sample> samples_;
};

// ---- speech --------------------------------------------------------------------------------

std::vector<std::int16_t> g_pcm;  // the sample speech as s16, cycled

void fill(std::vector<std::int16_t>& buf, std::size_t offset, std::size_t n) {
  buf.resize(n);
  const std::size_t N = g_pcm.size();
  for (std::size_t j = 0; j < n; ++j) buf[j] = g_pcm[(offset + j) % N];
}

// The HTTP status of a refused upgrade (nothing when the handshake got no answer).
std::string http_status(const WsClient& c) {
  const int st = c.refused_status();
  return st >= 300 ? " (HTTP " + std::to_string(st) + ")" : "";
}

std::string start_json(const std::string& id) {
  return json{{"type", "start"}, {"format", "s16le"}, {"sample_rate", kRate}, {"stream", id}}.dump();
}

std::uint64_t expected_frames(std::uint64_t samples) { return samples * kFps / kRate; }

// ---- one utterance on an ingest connection -------------------------------------------------

struct UttResult {
  bool ok = false;
  bool connection_usable = false;
  std::uint64_t expected = 0, received = 0, end_frames = 0;
  std::string error;
};

// Reads what the client holds (and, with wait_s > 0, waits up to wait_s for one message) and
// accounts it. Returns false on a protocol problem (r.error set) or, with wait_s > 0, on a
// timeout/closed connection.
struct UttState {
  std::string id;
  std::uint64_t frames = 0;
  bool ended = false;
  json end;
};

bool frame_seq(UttState& st, unsigned long long seq, UttResult& r, bool count_progress) {
  if (seq != st.frames) {
    r.error = "frame seq " + std::to_string(seq) + " where " + std::to_string(st.frames) + " was due";
    return false;
  }
  ++st.frames;
  if (count_progress) g_prog.frames_rx.fetch_add(1, std::memory_order_relaxed);
  return true;
}

bool handle(UttState& st, const std::string& m, UttResult& r, bool count_progress) {
  // Frames, the bulk, without a full parse (the daemon writes "type" first, protocols.md §2.2).
  static constexpr std::string_view kFrame = "{\"type\":\"frame\",\"seq\":";
  if (m.compare(0, kFrame.size(), kFrame) == 0)
    return frame_seq(st, std::strtoull(m.c_str() + kFrame.size(), nullptr, 10), r, count_progress);
  const json j = json::parse(m, nullptr, false);
  if (!j.is_object() || !j.contains("type")) {
    r.error = "not a JSON message: " + m.substr(0, 120);
    return false;
  }
  const std::string type = j["type"].is_string() ? j["type"].get<std::string>() : "";
  if (type == "frame") {
    const auto it = j.find("seq");
    return frame_seq(st, it != j.end() && it->is_number_unsigned() ? it->get<unsigned long long>() : ~0ull, r,
                     count_progress);
  }
  if (type == "end") {
    st.ended = true;
    st.end = j;
    return true;
  }
  if (type == "hello") return true;  // a re-announcement: harmless
  r.error = "unexpected message: " + m.substr(0, 200);
  return false;
}

UttResult run_utterance(WsClient& c, const std::string& id, std::size_t offset, std::size_t n, const Options& o,
                        bool count_progress) {
  UttResult r;
  r.expected = expected_frames(n);
  UttState st;
  st.id = id;
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(120.0 + 3.0 * static_cast<double>(n) / kRate));
  if (!c.send_text(start_json(id), 10)) {
    r.error = "send start: " + c.error();
    return r;
  }
  // The hello that acknowledges the start.
  for (;;) {
    const auto m = c.read(10);
    if (!m) {
      r.error = c.closed() ? "connection closed before the hello (" + c.error() + ")" : "no hello within 10 s";
      return r;
    }
    const json j = json::parse(*m, nullptr, false);
    if (j.is_object() && j.value("type", "") == "hello" && j.contains("stream") && j["stream"].is_object() &&
        j["stream"].value("id", "") == id)
      break;
    r.error = "start answered with " + m->substr(0, 200);
    return r;
  }
  std::vector<std::int16_t> buf;
  for (std::size_t sent = 0; sent < n;) {
    if (g_phase_stop || g_abort) {
      r.error = "phase aborted";
      return r;
    }
    if (Clock::now() > deadline) {
      r.error = "utterance deadline passed while sending";
      return r;
    }
    const std::size_t k = std::min(kChunk, n - sent);
    fill(buf, offset + sent, k);
    if (!c.send_binary(buf.data(), k * 2, o.stall_s)) {
      r.error = "send audio at " + std::to_string(sent) + " of " + std::to_string(n) + " samples: " + c.error();
      return r;
    }
    sent += k;
    while (const auto m = c.read(0)) {
      if (!handle(st, *m, r, count_progress)) return r;
      if (st.ended) {
        r.error = "end before stop: " + st.end.dump();
        return r;
      }
    }
  }
  if (!c.send_text("{\"type\":\"stop\"}", o.stall_s)) {
    r.error = "send stop: " + c.error();
    return r;
  }
  while (!st.ended) {
    if (Clock::now() > deadline) {
      r.error = "utterance deadline passed waiting for the end (" + std::to_string(st.frames) + "/" +
                std::to_string(r.expected) + " frames)";
      return r;
    }
    const auto m = c.read(o.stall_s);
    if (!m) {
      r.error = (c.closed() ? "connection closed (" + c.error() + ")" : "no message for " + fmt("%.0f", o.stall_s) + " s") +
                " waiting for the end, " + std::to_string(st.frames) + "/" + std::to_string(r.expected) + " frames";
      return r;
    }
    if (!handle(st, *m, r, count_progress)) return r;
  }
  r.received = st.frames;
  r.end_frames = st.end.value("frames", static_cast<std::uint64_t>(0));
  r.connection_usable = true;
  const std::string reason = st.end.value("reason", "");
  const double dur = st.end.value("duration_s", -1.0);
  if (st.end.value("stream", "") != id) r.error = "end of another stream: " + st.end.dump();
  else if (reason != "stop") r.error = "end reason " + reason;
  else if (r.received != r.expected || r.end_frames != r.expected)
    r.error = "frames: expected " + std::to_string(r.expected) + ", received " + std::to_string(r.received) +
              ", end says " + std::to_string(r.end_frames);
  else if (std::fabs(dur - static_cast<double>(n) / kRate) > 0.002)
    r.error = "end.duration_s " + std::to_string(dur) + " for " + std::to_string(static_cast<double>(n) / kRate) + " s";
  r.ok = r.error.empty();
  return r;
}

// ---- the audio phase -----------------------------------------------------------------------

struct AudioTotals {
  std::atomic<std::uint64_t> utts{0}, utts_ok{0}, mismatches{0}, failures{0};
  std::atomic<std::uint64_t> expected{0}, received{0}, end_frames{0};
  std::atomic<std::uint64_t> samples_ok{0};
  std::atomic<std::uint64_t> connects{0}, connect_failures{0};
};

// Utterance lengths of stream k: `budget` samples split into pieces of about `nominal`, each
// shortened by a stream- and utterance-dependent fraction of a second (so n·30/16000 is rarely
// whole), none shorter than 1 s (the remainder joins the last one).
std::vector<std::size_t> plan_stream(std::size_t budget, std::size_t nominal, int k) {
  std::vector<std::size_t> v;
  std::size_t left = budget;
  for (std::size_t i = 0; left > 0; ++i) {
    const std::size_t jitter = (static_cast<std::size_t>(k) * 7919 + i * 104729) % kRate;
    std::size_t len = nominal > jitter + kRate ? nominal - jitter : nominal;
    if (len >= left || left - len < static_cast<std::size_t>(kRate)) len = left;
    v.push_back(len);
    left -= len;
  }
  return v;
}

void audio_stream(const Options& o, int k, const std::string& prefix, const std::vector<std::size_t>& plan,
                  AudioTotals& tot, bool count_progress) {
  std::unique_ptr<WsClient> c;
  int on_conn = 0;
  std::size_t offset = static_cast<std::size_t>(k) * 7919 * 13;
  for (std::size_t i = 0; i < plan.size() && !g_phase_stop && !g_abort; ++i) {
    const std::string id = prefix + std::to_string(k) + "-" + std::to_string(i);
    if (!c || on_conn >= o.utts_per_conn || c->closed()) {
      if (c) c->close();
      c = std::make_unique<WsClient>();
      tot.connects.fetch_add(1);
      if (!c->connect(static_cast<std::uint16_t>(o.port), "/v1/ingest", {}, 10)) {
        tot.connect_failures.fetch_add(1);
        tot.failures.fetch_add(1);
        tot.utts.fetch_add(1);
        g_prog.utts_bad.fetch_add(1);
        note_failure("stream " + id + ": connect /v1/ingest: " + c->error() +
                     http_status(*c));
        c.reset();
        std::this_thread::sleep_for(std::chrono::seconds(1));
        continue;
      }
      on_conn = 0;
    }
    const UttResult r = run_utterance(*c, id, offset, plan[i], o, count_progress);
    offset += plan[i];
    ++on_conn;
    tot.utts.fetch_add(1);
    tot.expected.fetch_add(r.expected);
    tot.received.fetch_add(r.received);
    tot.end_frames.fetch_add(r.end_frames);
    if (r.ok) {
      tot.utts_ok.fetch_add(1);
      tot.samples_ok.fetch_add(plan[i]);
      g_prog.utts_ok.fetch_add(1);
    } else {
      g_prog.utts_bad.fetch_add(1);
      if (r.connection_usable) tot.mismatches.fetch_add(1);  // it ended, but its frames do not add up
      else tot.failures.fetch_add(1);                       // refused, stuck, cut
      note_failure("stream " + id + " (" + std::to_string(plan[i]) + " samples): " + r.error);
      if (!r.connection_usable) c.reset();  // drop it (no close handshake on a broken connection)
    }
  }
  if (c) c->close();
}

// ---- churn ---------------------------------------------------------------------------------

enum Kind { kSubClose, kSubDrop, kIngestClose, kIngestDrop, kIngestReset, kKinds };
const char* kKindName[kKinds] = {"subscriber, close", "subscriber, TCP drop", "ingest 0.2 s, close",
                                 "ingest, TCP drop after audio", "ingest, reset mid-message"};

// Of every 20 cycles: 2 ingest with close, 1 ingest dropped after audio, 1 ingest reset in the
// middle of a binary message, 4 subscribers dropped, 12 subscribers closed.
Kind kind_of(std::uint64_t i) {
  switch (i % 20) {
    case 0:
    case 10: return kIngestClose;
    case 5: return kIngestDrop;
    case 15: return kIngestReset;
    case 3:
    case 7:
    case 13:
    case 17: return kSubDrop;
    default: return kSubClose;
  }
}

struct ChurnTotals {
  std::atomic<std::uint64_t> done[kKinds] = {}, failed[kKinds] = {};
  std::atomic<std::uint64_t> expected{0}, received{0}, end_frames{0};
};

bool sub_cycle(const Options& o, const std::string& target, bool drop, std::string& err) {
  WsClient c;
  if (!c.connect(static_cast<std::uint16_t>(o.port), target, {}, 5)) {
    err = "connect " + target + ": " + c.error() +
          http_status(c);
    return false;
  }
  const auto m = c.read(5);
  if (!m) {
    err = target + ": no hello within 5 s" + (c.closed() ? " (closed: " + c.error() + ")" : "");
    return false;
  }
  const json j = json::parse(*m, nullptr, false);
  if (!j.is_object() || j.value("type", "") != "hello") {
    err = target + ": first message is not a hello: " + m->substr(0, 160);
    return false;
  }
  if (!drop) c.close();
  return true;  // drop: the destructor closes the socket without a close frame
}

bool ingest_cycle(const Options& o, const std::string& id, Kind kind, ChurnTotals& tot, std::string& err) {
  if (kind == kIngestReset) {
    // The upgrade, the start, 50 ms for the hello, then half of a 3200-byte binary message and
    // a reset (SO_LINGER 0).
    if (!behave::test::ws_drop_mid_message(static_cast<std::uint16_t>(o.port), "/v1/ingest", start_json(id), 3200,
                                           1600, 0.05)) {
      err = id + ": upgrade/start/partial message failed";
      return false;
    }
    return true;
  }
  WsClient c;
  if (!c.connect(static_cast<std::uint16_t>(o.port), "/v1/ingest", {}, 5)) {
    err = id + ": connect /v1/ingest: " + c.error() +
          http_status(c);
    return false;
  }
  if (kind == kIngestDrop) {
    std::vector<std::int16_t> buf;
    fill(buf, std::hash<std::string>{}(id) % g_pcm.size(), kChunk);
    if (!c.send_text(start_json(id), 5)) {
      err = id + ": send start: " + c.error();
      return false;
    }
    const auto m = c.read(5);
    if (!m || json::parse(*m, nullptr, false).value("type", "") != "hello") {
      err = id + ": no hello: " + (m ? m->substr(0, 160) : c.error());
      return false;
    }
    if (!c.send_binary(buf.data(), buf.size() * 2, 5)) {
      err = id + ": send audio: " + c.error();
      return false;
    }
    return true;  // dropped by the destructor, the stream open
  }
  // 0.2 s in two messages, stop, every frame and the end, close.
  Options q = o;
  q.stall_s = 10;
  const UttResult r = run_utterance(c, id, std::hash<std::string>{}(id) % g_pcm.size(), 2 * kChunk, q, false);
  tot.expected.fetch_add(r.expected);
  tot.received.fetch_add(r.received);
  tot.end_frames.fetch_add(r.end_frames);
  if (!r.ok) {
    err = id + ": " + r.error;
    return false;
  }
  c.close();
  return true;
}

void churn_thread(const Options& o, int t, const std::string& prefix, std::atomic<std::uint64_t>& next,
                  std::uint64_t total, ChurnTotals& tot) {
  std::string last_ingest = "nosuch-stream";
  for (;;) {
    if (g_phase_stop || g_abort) return;
    const std::uint64_t i = next.fetch_add(1);
    if (i >= total) return;
    const Kind kind = kind_of(i);
    std::string err;
    bool ok;
    if (kind == kSubClose || kind == kSubDrop) {
      std::string target;
      switch ((i / 20) % 4) {
        case 0: target = "/v1/frames"; break;
        case 1: target = "/v1/frames?stream=auto"; break;
        case 2: target = "/v1/frames?stream=" + last_ingest; break;  // often still releasing its frames
        default: target = "/v1/frames?stream=never-" + std::to_string(i); break;
      }
      ok = sub_cycle(o, target, kind == kSubDrop, err);
    } else {
      const std::string id = prefix + std::to_string(t) + "-" + std::to_string(i);
      last_ingest = id;
      ok = ingest_cycle(o, id, kind, tot, err);
    }
    tot.done[kind].fetch_add(1);
    if (!ok) {
      tot.failed[kind].fetch_add(1);
      note_failure(std::string("churn cycle ") + std::to_string(i) + " (" + kKindName[kind] + "): " + err);
    }
    g_prog.cycles.fetch_add(1, std::memory_order_relaxed);
  }
}

// ---- idle ----------------------------------------------------------------------------------

struct Idle {
  bool reached = false;  // no stream and no WebSocket client within --idle-timeout-s
  double waited_s = 0;
  ProcStat st;
};

// Waits until the daemon has no stream and no WebSocket client, then (given a reference) up to
// 20 s for its fds and threads to come back to the reference, then takes the idle sample.
Idle wait_idle(const Options& o, Recorder& rec, const std::optional<ProcStat>& ref) {
  Idle r;
  const auto t0 = Clock::now();
  const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.idle_timeout_s));
  auto next_sample = Clock::now();
  while (Clock::now() < deadline) {
    const auto h = behave::test::http_get(static_cast<std::uint16_t>(o.port), "/healthz", {}, 5);
    const auto m = behave::test::http_get(static_cast<std::uint16_t>(o.port), "/metrics", {}, 5);
    const json hj = json::parse(h.body, nullptr, false);
    const long long streams = hj.is_object() ? hj.value("streams", -1LL) : -1;
    const double clients = m.status == 200 ? metric_sum(m.body, "behave_ws_clients") : -1;
    if (streams == 0 && clients == 0) {
      r.reached = true;
      break;
    }
    if (!proc_stat(o.pid).alive) break;
    if (Clock::now() >= next_sample) {  // keep the series going while the release clock drains
      rec.sample(true);
      next_sample = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.sample_s));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  // Settling: with a reference, until fds and threads are back to it (at most 20 s); without
  // (the baseline), the lowest fd count seen over 2 s (our own /healthz and /metrics requests
  // leave a socket open in the daemon for a moment).
  r.st = proc_stat(o.pid);
  if (r.reached) {
    const auto settle = Clock::now() + std::chrono::seconds(ref ? 20 : 2);
    for (;;) {
      const ProcStat now = proc_stat(o.pid);
      if (!now.alive) break;
      if (ref || now.fds < r.st.fds || (now.fds == r.st.fds && now.threads < r.st.threads)) r.st = now;
      if (ref && r.st.fds <= ref->fds && r.st.threads <= ref->threads) break;
      if (Clock::now() >= settle) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
  }
  r.waited_s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (r.st.alive) rec.sample(true, &r.st);
  else rec.sample(true);
  return r;
}

// ---- phases --------------------------------------------------------------------------------

struct PhaseReport {
  std::string name;
  bool ran = false;
  double t_begin = 0, t_end = 0;
  double audio_target_h = 0;
  std::uint64_t cycles_target = 0;
  // audio
  std::uint64_t utts = 0, utts_ok = 0, mismatches = 0, failures = 0, expected = 0, received = 0, end_frames = 0;
  double audio_done_h = 0;
  // churn
  std::uint64_t cycles = 0, cycle_failures = 0;
  std::uint64_t kind_done[kKinds] = {}, kind_failed[kKinds] = {};
  bool aborted = false;
  std::string abort_reason;
};

// Runs `work` (which spawns and joins its threads) while a sampler records every sample_s and a
// watchdog aborts the phase if its progress counter stands still for 2 x stall_s.
void run_sampled(const Options& o, Recorder& rec, PhaseReport& rep, const std::function<void()>& work) {
  g_phase_stop = false;
  std::atomic<bool> done{false};
  std::thread sampler([&] {
    auto next = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.sample_s));
    std::uint64_t last_progress = ~0ull;
    auto last_change = Clock::now();
    while (!done) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (done) break;
      const std::uint64_t p = g_prog.frames_rx.load() + g_prog.cycles.load() + g_prog.utts_ok.load() + g_prog.utts_bad.load();
      if (p != last_progress) {
        last_progress = p;
        last_change = Clock::now();
      } else if (!g_phase_stop && Clock::now() - last_change > std::chrono::duration<double>(2 * o.stall_s)) {
        rep.aborted = true;
        rep.abort_reason = "no progress for " + std::to_string(static_cast<int>(2 * o.stall_s)) + " s";
        note_failure("phase " + rep.name + ": " + rep.abort_reason + ", aborting it");
        g_phase_stop = true;
      }
      if (Clock::now() >= next) {
        if (!rec.sample(true)) {
          rep.aborted = true;
          rep.abort_reason = "the daemon is gone";
          g_abort = true;
        }
        next += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.sample_s));
        if (next < Clock::now()) next = Clock::now();
      }
    }
  });
  work();
  done = true;
  sampler.join();
}

void reset_progress() {
  g_base_frames += g_prog.frames_rx.load();
  g_base_cycles += g_prog.cycles.load();
  g_prog.frames_rx = 0;
  g_prog.cycles = 0;
  g_prog.utts_ok = 0;
  g_prog.utts_bad = 0;
}

PhaseReport audio_phase(const Options& o, Recorder& rec, const std::string& name, double hours, int streams,
                        double utterance_s, const std::string& prefix) {
  PhaseReport rep;
  rep.name = name;
  rep.ran = true;
  rep.audio_target_h = hours;
  reset_progress();
  rec.set_phase(name, hours, 0);
  rep.t_begin = rec.elapsed();
  rec.sample(true);
  const auto total = static_cast<std::size_t>(std::llround(hours * 3600.0 * kRate));
  const auto nominal = static_cast<std::size_t>(std::llround(utterance_s * kRate));
  AudioTotals tot;
  run_sampled(o, rec, rep, [&] {
    std::vector<std::thread> th;
    for (int k = 0; k < streams; ++k) {
      const std::size_t budget = total / static_cast<std::size_t>(streams) +
                                 (static_cast<std::size_t>(k) < total % static_cast<std::size_t>(streams) ? 1 : 0);
      th.emplace_back([&, k, budget] { audio_stream(o, k, prefix, plan_stream(budget, nominal, k), tot, true); });
    }
    for (auto& t : th) t.join();
  });
  rep.t_end = rec.elapsed();
  rec.sample(true);  // the phase's last sample
  rep.utts = tot.utts;
  rep.utts_ok = tot.utts_ok;
  rep.mismatches = tot.mismatches;
  rep.failures = tot.failures;
  rep.expected = tot.expected;
  rep.received = tot.received;
  rep.end_frames = tot.end_frames;
  rep.audio_done_h = static_cast<double>(tot.samples_ok) / kRate / 3600.0;
  return rep;
}

PhaseReport churn_phase(const Options& o, Recorder& rec, const std::string& name, std::uint64_t cycles, int threads,
                        const std::string& prefix) {
  PhaseReport rep;
  rep.name = name;
  rep.ran = true;
  rep.cycles_target = cycles;
  reset_progress();
  rec.set_phase(name, 0, cycles);
  rep.t_begin = rec.elapsed();
  rec.sample(true);
  ChurnTotals tot;
  std::atomic<std::uint64_t> next{0};
  run_sampled(o, rec, rep, [&] {
    std::vector<std::thread> th;
    for (int t = 0; t < threads; ++t) th.emplace_back([&, t] { churn_thread(o, t, prefix, next, cycles, tot); });
    for (auto& t : th) t.join();
  });
  rep.t_end = rec.elapsed();
  rec.sample(true);
  for (int k = 0; k < kKinds; ++k) {
    rep.kind_done[k] = tot.done[k];
    rep.kind_failed[k] = tot.failed[k];
    rep.cycles += tot.done[k];
    rep.cycle_failures += tot.failed[k];
  }
  rep.expected = tot.expected;
  rep.received = tot.received;
  rep.end_frames = tot.end_frames;
  return rep;
}

// ---- RSS rule ------------------------------------------------------------------------------

struct RssVerdict {
  bool have = false;
  double ref = 0, end = 0, growth_pct = 0;
  std::size_t ref_samples = 0;
  double warm_s = 0;
  bool have_slope = false;
  double slope = 0;  // MB per audio hour, or per 10000 cycles, over the phase's second half
  std::string note;
};

// See the header.
RssVerdict rss_rule(const std::vector<Sample>& all, const std::string& phase, double warmup_frac, double min_warmup_s,
                    double sample_s, bool by_audio) {
  RssVerdict v;
  std::vector<Sample> s;
  for (const auto& x : all)
    if (x.phase == phase) s.push_back(x);
  if (s.size() < 2) {
    v.note = "fewer than 2 samples";
    return v;
  }
  const double t0 = s.front().t, T = s.back().t - t0;
  v.warm_s = std::max(warmup_frac * T, min_warmup_s);
  const double w = t0 + v.warm_s, w2 = w + std::max(0.10 * T, sample_s);
  std::vector<double> win;
  for (std::size_t i = 0; i + 1 < s.size(); ++i)  // never the last sample: it is what is compared
    if (s[i].t >= w && s[i].t < w2) win.push_back(s[i].rss_mb);
  if (win.empty())
    for (std::size_t i = 0; i + 1 < s.size(); ++i)
      if (s[i].t >= w) {
        win.push_back(s[i].rss_mb);
        v.note = "no sample in the reference window: the first sample after the warm-up";
        break;
      }
  if (win.empty()) {
    v.note = "the phase (" + std::to_string(static_cast<int>(T)) + " s) is too short: no sample after its " +
             std::to_string(static_cast<int>(v.warm_s)) + " s warm-up but the last";
    return v;
  }
  std::sort(win.begin(), win.end());
  v.ref = win.size() % 2 ? win[win.size() / 2] : (win[win.size() / 2 - 1] + win[win.size() / 2]) / 2;
  v.ref_samples = win.size();
  v.end = s.back().rss_mb;
  v.growth_pct = v.ref > 0 ? 100.0 * (v.end - v.ref) / v.ref : 0;
  v.have = true;
  // The trend over the phase's second half (least squares, RSS against the work done): about 0
  // once the RSS has levelled off, positive for a leak.
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& x : s)
    if (x.t >= t0 + T / 2) {
      const double work = by_audio ? x.audio_h : static_cast<double>(x.cycles) / 10000.0;
      n += 1, sx += work, sy += x.rss_mb, sxx += work * work, sxy += work * x.rss_mb;
    }
  if (n >= 3 && n * sxx - sx * sx > 1e-12) {
    v.slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    v.have_slope = true;
  }
  return v;
}

// ---- SVG -----------------------------------------------------------------------------------

std::string xml_escape(const std::string& s) {
  std::string r;
  for (char c : s) {
    if (c == '<') r += "&lt;";
    else if (c == '>') r += "&gt;";
    else if (c == '&') r += "&amp;";
    else r += c;
  }
  return r;
}

// Three stacked panels (RSS, fds, threads) over elapsed time, phase boundaries dashed.
bool write_svg(const std::string& path, const std::vector<Sample>& s, const std::string& title) {
  std::ofstream out(path);
  if (!out) return false;
  constexpr double W = 960, PH = 170, L = 70, R = 20, T0 = 50, GAP = 40;
  const double H = T0 + 3 * (PH + GAP) + 10;
  const double tmax = s.empty() ? 1 : std::max(1.0, s.back().t);
  auto X = [&](double t) { return L + (W - L - R) * t / tmax; };
  out << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W
      << ' ' << H << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
  out << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  out << "<text x=\"" << L << "\" y=\"22\" font-size=\"14\">" << xml_escape(title) << "</text>\n";
  struct Series {
    const char* name;
    const char* color;
    std::function<double(const Sample&)> get;
  };
  const Series series[3] = {{"RSS (MB)", "#1f77b4", [](const Sample& x) { return x.rss_mb; }},
                            {"open fds", "#d62728", [](const Sample& x) { return static_cast<double>(x.fds); }},
                            {"threads", "#2ca02c", [](const Sample& x) { return static_cast<double>(x.threads); }}};
  for (int p = 0; p < 3; ++p) {
    const double top = T0 + p * (PH + GAP), bottom = top + PH;
    double lo = 1e300, hi = -1e300;
    for (const auto& x : s) {
      lo = std::min(lo, series[p].get(x));
      hi = std::max(hi, series[p].get(x));
    }
    if (s.empty()) lo = 0, hi = 1;
    if (hi - lo < 1e-9) lo -= 1, hi += 1;
    const double pad = 0.05 * (hi - lo);
    lo -= pad;
    hi += pad;
    auto Y = [&](double v) { return bottom - PH * (v - lo) / (hi - lo); };
    out << "<rect x=\"" << L << "\" y=\"" << top << "\" width=\"" << (W - L - R) << "\" height=\"" << PH
        << "\" fill=\"none\" stroke=\"#999\"/>\n";
    out << "<text x=\"" << L << "\" y=\"" << top - 6 << "\" font-weight=\"bold\">" << series[p].name << "</text>\n";
    for (int g = 0; g <= 4; ++g) {
      const double v = lo + (hi - lo) * g / 4;
      char b[64];
      std::snprintf(b, sizeof b, "%.1f", v);
      out << "<line x1=\"" << L << "\" x2=\"" << W - R << "\" y1=\"" << Y(v) << "\" y2=\"" << Y(v)
          << "\" stroke=\"#eee\"/>\n<text x=\"" << L - 6 << "\" y=\"" << Y(v) + 4 << "\" text-anchor=\"end\">" << b
          << "</text>\n";
    }
    std::string prev;
    int nth = 0;
    for (const auto& x : s)
      if (x.phase != prev) {
        prev = x.phase;
        out << "<line x1=\"" << X(x.t) << "\" x2=\"" << X(x.t) << "\" y1=\"" << top << "\" y2=\"" << bottom
            << "\" stroke=\"#888\" stroke-dasharray=\"4,3\"/>\n";
        if (p == 0)  // staggered: short phases' labels would overlap
          out << "<text x=\"" << X(x.t) + 3 << "\" y=\"" << top + 12 + 12 * (nth++ % 3) << "\" fill=\"#555\">"
              << xml_escape(x.phase) << "</text>\n";
      }
    out << "<polyline fill=\"none\" stroke=\"" << series[p].color << "\" stroke-width=\"1.5\" points=\"";
    for (const auto& x : s) out << X(x.t) << ',' << Y(series[p].get(x)) << ' ';
    out << "\"/>\n";
    if (p == 2)
      for (int g = 0; g <= 5; ++g) {
        const double t = tmax * g / 5;
        out << "<text x=\"" << X(t) << "\" y=\"" << bottom + 14 << "\" text-anchor=\"middle\">" << static_cast<long long>(t)
            << " s</text>\n";
      }
  }
  out << "</svg>\n";
  return static_cast<bool>(out);
}


double rss_max(const std::vector<Sample>& all, const std::string& phase) {
  double m = 0;
  for (const auto& x : all)
    if (x.phase == phase) m = std::max(m, x.rss_mb);
  return m;
}

std::string get_metrics(const Options& o) {
  const auto r = behave::test::http_get(static_cast<std::uint16_t>(o.port), "/metrics", {}, 5);
  return r.status == 200 ? r.body : std::string();
}

// The daemon's counters that say something about a phase (differences between its idle samples).
struct Counters {
  double release_dropped = 0, ws_dropped = 0, late = 0, refused = 0, ingest_errors = 0, stream_errors = 0,
         started = 0;
};
Counters counters(const std::string& m) {
  Counters c;
  c.release_dropped = metric_sum(m, "behave_frames_dropped_total{output=\"release\"}");
  c.ws_dropped = metric_sum(m, "behave_frames_dropped_total{output=\"ws\"}");
  c.late = metric_sum(m, "behave_frames_late_total");
  c.refused = metric_sum(m, "behave_ws_refused_total");
  c.ingest_errors = metric_sum(m, "behave_ingest_errors_total");
  c.stream_errors = metric_sum(m, "behave_stream_errors_total");
  c.started = metric_sum(m, "behave_streams_started_total");
  return c;
}
Counters operator-(const Counters& a, const Counters& b) {
  return {a.release_dropped - b.release_dropped, a.ws_dropped - b.ws_dropped, a.late - b.late, a.refused - b.refused,
          a.ingest_errors - b.ingest_errors, a.stream_errors - b.stream_errors, a.started - b.started};
}

// A load phase's idle samples before and after it, and the daemon's counters at both.
struct Around {
  ProcStat before, after;
  Counters delta;
};

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse_args(argc, argv);
  ::signal(SIGPIPE, SIG_IGN);
  {
    const auto speech = behave::features::load_audio(BEHAVE_SAMPLE_WAV);
    g_pcm.resize(speech.size());
    for (std::size_t j = 0; j < speech.size(); ++j)
      g_pcm[j] = static_cast<std::int16_t>(std::lrint(std::clamp(speech[j], -1.0f, 1.0f) * 32767.0f));
  }
  const auto t0 = Clock::now();
  Recorder rec(o, t0);
  std::printf(
      "soak: behaved pid %d on port %d; audio %.3f h by %d streams (utterances ~%.0f s, %d per connection); %lld churn "
      "cycles by %d threads; a sample every %.1f s to %s\n",
      o.pid, o.port, o.audio_hours, o.streams, o.utterance_s, o.utts_per_conn, o.cycles, o.churn_threads, o.sample_s,
      o.out.c_str());
  std::printf("soak: RSS rule: warm-up = the first max(%.0f %% of a phase's duration, 2 x %.0f s (audio) / 2 s (churn));"
              " reference = median RSS of the samples in the next max(10 %%, %.0f s); growth = last sample vs reference,"
              " goal <= %.1f %%; fds and threads at idle after a phase <= before it\n",
              o.warmup_pct, o.utterance_s, o.sample_s, o.rss_growth_pct);
  std::fflush(stdout);

  std::vector<PhaseReport> reps;
  std::vector<std::string> problems;
  struct IdlePoint {
    std::string name;
    Idle idle;
    Counters c;
  };
  std::vector<IdlePoint> idles;
  auto idle_point = [&](const std::string& name, const std::optional<ProcStat>& ref) {
    reset_progress();
    rec.set_phase(name, 0, 0);
    const Idle i = wait_idle(o, rec, ref);
    idles.push_back({name, i, counters(get_metrics(o))});
  };

  if (o.warmup) {
    auto a = audio_phase(o, rec, "warmup", std::min(o.streams, 4) * 6.0 / 3600.0, std::min(o.streams, 4), 3.0, "warm-");
    a.name = "warmup (audio)";
    reps.push_back(a);
    if (!g_abort) {
      auto c = churn_phase(o, rec, "warmup", 40, std::min(o.churn_threads, 2), "warmc-");
      c.name = "warmup (churn)";
      reps.push_back(c);
    }
  }
  if (!g_abort) idle_point("idle0", std::nullopt);
  int audio_idx = -1, churn_idx = -1;
  std::optional<Around> audio_res, churn_res;
  if (o.audio_hours > 0 && !g_abort) {
    reps.push_back(audio_phase(o, rec, "audio", o.audio_hours, o.streams, o.utterance_s, "soak-"));
    audio_idx = static_cast<int>(reps.size()) - 1;
    if (!g_abort) {
      const IdlePoint before = idles.back();
      idle_point("idle1", before.idle.st);
      audio_res = Around{before.idle.st, idles.back().idle.st, idles.back().c - before.c};
    }
  }
  if (o.cycles > 0 && !g_abort) {
    reps.push_back(churn_phase(o, rec, "churn", static_cast<std::uint64_t>(o.cycles), o.churn_threads, "churn-"));
    churn_idx = static_cast<int>(reps.size()) - 1;
    if (!g_abort) {
      const IdlePoint before = idles.back();
      idle_point("idle2", before.idle.st);
      churn_res = Around{before.idle.st, idles.back().idle.st, idles.back().c - before.c};
    }
  }
  const std::vector<Sample> samples = rec.samples();

  char title[256];
  std::snprintf(title, sizeof title, "behaved soak: %.2f h audio by %d streams, %lld churn cycles (pid %d)", o.audio_hours,
                o.streams, o.cycles, o.pid);
  if (!write_svg(o.svg, samples, title)) problems.push_back("cannot write " + o.svg);

  // ---- summary
  const double wf = o.warmup_pct / 100.0;
  const RssVerdict rv_audio =
      audio_idx >= 0 ? rss_rule(samples, "audio", wf, 2 * o.utterance_s, o.sample_s, true) : RssVerdict{};
  const RssVerdict rv_churn = churn_idx >= 0 ? rss_rule(samples, "churn", wf, 2.0, o.sample_s, false) : RssVerdict{};

  std::printf("\n== soak summary (%.0f s)\n", rec.elapsed());
  std::printf("%-16s %8s %9s %13s %12s %12s %12s %9s %9s\n", "phase", "dur_s", "audio_h", "utts_ok/all", "frames_exp",
              "frames_rx", "end.frames", "cycles", "failures");
  for (const auto& r : reps) {
    const std::uint64_t fails = r.failures + r.mismatches + r.cycle_failures + (r.aborted ? 1 : 0);
    std::printf("%-16s %8.1f %9.4f %6llu/%-6llu %12llu %12llu %12llu %9llu %9llu%s\n", r.name.c_str(), r.t_end - r.t_begin,
                r.audio_done_h, static_cast<unsigned long long>(r.utts_ok), static_cast<unsigned long long>(r.utts),
                static_cast<unsigned long long>(r.expected), static_cast<unsigned long long>(r.received),
                static_cast<unsigned long long>(r.end_frames), static_cast<unsigned long long>(r.cycles),
                static_cast<unsigned long long>(fails), r.aborted ? ("  ABORTED: " + r.abort_reason).c_str() : "");
  }
  std::printf("\n%-8s %11s %11s %11s %9s %14s %17s\n", "phase", "RSS_ref_MB", "RSS_end_MB", "RSS_max_MB", "growth",
              "fds idle b->a", "threads idle b->a");
  auto res_row = [&](const char* name, const RssVerdict& v, const std::optional<Around>& ba) {
    std::printf("%-8s %11s %11s %11.1f %9s %14s %17s\n", name, v.have ? fmt("%.1f", v.ref).c_str() : "-",
                v.have ? fmt("%.1f", v.end).c_str() : "-", rss_max(samples, name),
                v.have ? fmt("%+.2f %%", v.growth_pct).c_str() : "-",
                ba ? (std::to_string(ba->before.fds) + " -> " + std::to_string(ba->after.fds)).c_str() : "-",
                ba ? (std::to_string(ba->before.threads) + " -> " + std::to_string(ba->after.threads)).c_str() : "-");
  };
  if (audio_idx >= 0) res_row("audio", rv_audio, audio_res);
  if (churn_idx >= 0) res_row("churn", rv_churn, churn_res);
  if (rv_audio.have_slope || rv_churn.have_slope) {
    std::printf("RSS trend over each phase's second half (least squares; about 0 when levelled off):");
    if (rv_audio.have_slope) std::printf("  audio %+.1f MB per audio hour", rv_audio.slope);
    if (rv_churn.have_slope) std::printf("  churn %+.1f MB per 10000 cycles", rv_churn.slope);
    std::printf("\n");
  }
  std::printf("idle samples:\n");
  for (const auto& i : idles)
    std::printf("  %s: RSS %.1f MB, %d fds, %d threads (no stream and no client %s, after %.1f s)\n", i.name.c_str(),
                i.idle.st.rss_mb, i.idle.st.fds, i.idle.st.threads, i.idle.reached ? "reached" : "NOT reached",
                i.idle.waited_s);
  auto counter_row = [&](const char* name, const std::optional<Around>& ba) {
    if (!ba) return;
    const Counters& c = ba->delta;
    std::printf("  %s: streams started %.0f, frames dropped: release %.0f, ws send queue %.0f; late %.0f; upgrades refused "
                "%.0f; ingest errors %.0f; stream errors %.0f\n",
                name, c.started, c.release_dropped, c.ws_dropped, c.late, c.refused, c.ingest_errors, c.stream_errors);
  };
  std::printf("daemon counters (/metrics, idle after minus idle before):\n");
  counter_row("audio", audio_res);
  counter_row("churn", churn_res);
  if (churn_idx >= 0) {
    const auto& r = reps[static_cast<std::size_t>(churn_idx)];
    std::printf("churn cycles by kind:\n");
    for (int k = 0; k < kKinds; ++k)
      std::printf("  %-30s %9llu (%llu failed)\n", kKindName[k], static_cast<unsigned long long>(r.kind_done[k]),
                  static_cast<unsigned long long>(r.kind_failed[k]));
  }

  // ---- verdict
  std::printf("\n== verdict\n");
  bool pass = true;
  auto goal = [&](bool ok, const std::string& what) {
    std::printf("  %s  %s\n", ok ? "PASS" : "FAIL", what.c_str());
    pass = pass && ok;
  };
  for (const auto& p : problems) goal(false, p);
  if (g_abort) goal(false, "the run was aborted (the daemon is gone)");
  for (const auto& i : idles)
    if (!i.idle.reached)
      goal(false, i.name + ": the daemon still had streams or clients after " + fmt("%.0f", o.idle_timeout_s) + " s");
  for (const auto& r : reps) {
    const bool is_audio = r.audio_target_h > 0;
    if (r.aborted) goal(false, r.name + ": aborted: " + r.abort_reason);
    if (is_audio) {
      goal(r.mismatches == 0 && r.failures == 0 && r.utts_ok == r.utts && r.expected == r.received &&
               r.received == r.end_frames,
           r.name + ": every frame accounted for: " + std::to_string(r.utts_ok) + "/" + std::to_string(r.utts) +
               " utterances, frames expected " + std::to_string(r.expected) + ", received " + std::to_string(r.received) +
               ", end.frames " + std::to_string(r.end_frames) + "; " + std::to_string(r.mismatches) + " mismatched, " +
               std::to_string(r.failures) + " failed (refused/stuck/cut)");
      goal(r.audio_done_h >= r.audio_target_h * (1 - 1e-9),
           r.name + ": audio ingested and accounted " + fmt("%.4f", r.audio_done_h) + " h of " +
               fmt("%.4f", r.audio_target_h) + " h");
    } else {
      const bool warm = r.name.rfind("warmup", 0) == 0;
      const std::uint64_t allowed = warm ? 0 : static_cast<std::uint64_t>(o.max_churn_failures);
      goal(r.cycle_failures <= allowed && r.cycles == r.cycles_target,
           r.name + ": churn cycles " + std::to_string(r.cycles) + "/" + std::to_string(r.cycles_target) + ", " +
               std::to_string(r.cycle_failures) + " failed (allowed " + std::to_string(allowed) + ")");
    }
  }
  int not_evaluated = 0;
  auto rss_goal = [&](const char* name, const RssVerdict& v) {
    if (!v.have) {
      ++not_evaluated;
      std::printf("  SKIP  %s: RSS growth not evaluated: %s\n", name, v.note.c_str());
      return;
    }
    goal(v.growth_pct <= o.rss_growth_pct,
         std::string(name) + ": RSS growth after a " + fmt("%.0f", v.warm_s) + " s warm-up " + fmt("%+.2f", v.growth_pct) +
             " % (reference " + fmt("%.1f", v.ref) + " MB = median of " + std::to_string(v.ref_samples) +
             " sample(s), last " + fmt("%.1f", v.end) + " MB; goal <= " + fmt("%.1f", o.rss_growth_pct) + " %)" +
             (v.note.empty() ? "" : " [" + v.note + "]"));
  };
  auto idle_goal = [&](const char* name, const std::optional<Around>& ba) {
    if (!ba) {
      goal(false, std::string(name) + ": no idle samples before/after");
      return;
    }
    goal(ba->after.fds <= ba->before.fds, std::string(name) + ": fds at idle " + std::to_string(ba->before.fds) + " -> " +
                                              std::to_string(ba->after.fds) + " (no growth allowed)");
    goal(ba->after.threads <= ba->before.threads, std::string(name) + ": threads at idle " +
                                                      std::to_string(ba->before.threads) + " -> " +
                                                      std::to_string(ba->after.threads) + " (no growth allowed)");
  };
  if (audio_idx >= 0) {
    rss_goal("audio", rv_audio);
    idle_goal("audio", audio_res);
    // Up to 60 s of computed frames wait for their release time (daemon/pipeline.hpp
    // max_waiting_frames); utterances no longer than that never overflow it, however fast.
    if (audio_res && o.utterance_s <= 60)
      goal(audio_res->delta.release_dropped == 0,
           "audio: no frame dropped on the release path (subscribers' 30 fps): " +
               fmt("%.0f", audio_res->delta.release_dropped) + " dropped");
    else if (audio_res && audio_res->delta.release_dropped > 0)
      std::printf("  note  audio: %.0f frames dropped on the release path: utterances of %.0f s ingested faster than real "
                  "time overflow the daemon's 60 s release buffer (expected; not a goal above 60 s)\n",
                  audio_res->delta.release_dropped, o.utterance_s);
  }
  if (churn_idx >= 0) {
    rss_goal("churn", rv_churn);
    idle_goal("churn", churn_res);
  }
  std::printf("series: %s, plot: %s\n", o.out.c_str(), o.svg.c_str());
  if (not_evaluated)
    std::printf("SOAK %s (%d RSS goal(s) not evaluated: phase too short)\n", pass ? "PASS" : "FAIL", not_evaluated);
  else
    std::printf("SOAK %s\n", pass ? "PASS" : "FAIL");
  return pass ? 0 : 1;
}
