// The configuration keys that only behaved reads (tests/unit/test_config_effects.cpp names them
// here), checked on the real daemon: a run at the defaults (A, the bundled model) and a few runs
// with many keys changed at once, each probed the same way on loopback (/healthz, /metrics, the
// viewer, /v1/audio, a subscriber of the local stream, one WebSocket and two UDP ingest streams,
// what a UDP, OSC, ZeroMQ and TCP peer receives, the CSV directory, the log), then compared key by
// key with expect_effect("/json/pointer", ...). Each run happens once per process and lasts a few
// seconds; every wait has a deadline.
#include <gtest/gtest.h>
#include <signal.h>
#include <sndfile.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <zmq.hpp>

#include "behave/features/audio.hpp"
#include "behave/net/udp_audio.hpp"
#include "daemon.hpp"
#include "process.hpp"
#include "wav.hpp"
#include "ws_client.hpp"

using namespace behave::test;
using nlohmann::json;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

namespace {

const std::string kSample = std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav";
const std::string kShort = std::string(BEHAVE_SOURCE_DIR) + "/tests/data/libri_0880.wav";  // 2.99 s: 89 frames
const std::string kToken = "s3cret", kFileToken = "from-the-file";

const std::vector<float>& speech() {
  static const std::vector<float> s = behave::features::load_audio(kSample);
  return s;
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// 99 s of speech (the sample four times): unpaced, it runs more than the 60 s release queue ahead.
const std::string& long_file() {
  static const std::string path = [] {
    const std::string p = temp_dir("effects_long") + "/long.wav";
    std::vector<float> x;
    for (int i = 0; i < 4; ++i) x.insert(x.end(), speech().begin(), speech().end());
    write_audio(p, x, 16000, 1, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
    return p;
  }();
  return path;
}

const std::string& token_file() {
  static const std::string path = [] {
    const std::string p = temp_dir("effects_token") + "/token";
    std::ofstream(p) << kFileToken << "\n";
    return p;
  }();
  return path;
}

void expect_effect(const std::string& key, bool changed_as_expected, const std::string& what) {
  EXPECT_TRUE(changed_as_expected) << key << ": " << what;
}

bool eventually(const std::function<bool()>& pred, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!pred()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(20ms);
  }
  return true;
}

// A loopback socket that a thread drains into `got` until stopped: UDP datagrams, or the lines
// of TCP connections accepted.
class Peer {
 public:
  explicit Peer(bool udp) : udp_(udp) {
    fd_ = ::socket(AF_INET, (udp ? SOCK_DGRAM : SOCK_STREAM) | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    if (!udp) ::listen(fd_, 4);
    socklen_t n = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n);
    port_ = ntohs(a.sin_port);
    th_ = std::thread([this] { run(); });
  }
  ~Peer() {
    stop_ = true;
    th_.join();
    for (int c : conns_) ::close(c);
    ::close(fd_);
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::vector<std::string> got() const {
    std::lock_guard<std::mutex> l(mu_);
    return got_;
  }
  std::size_t accepted() const {
    std::lock_guard<std::mutex> l(mu_);
    return conns_.size();
  }

 private:
  void run() {
    std::string partial;
    while (!stop_) {
      std::vector<pollfd> p{{fd_, POLLIN, 0}};
      {
        std::lock_guard<std::mutex> l(mu_);
        for (int c : conns_) p.push_back({c, POLLIN, 0});
      }
      if (::poll(p.data(), p.size(), 50) <= 0) continue;
      for (const auto& q : p) {
        if (!(q.revents & POLLIN)) continue;
        if (q.fd == fd_ && !udp_) {
          const int c = ::accept(fd_, nullptr, nullptr);
          std::lock_guard<std::mutex> l(mu_);
          if (c >= 0) conns_.push_back(c);
          continue;
        }
        char b[65536];
        const ssize_t n = ::recv(q.fd, b, sizeof b, 0);
        if (n <= 0) continue;
        std::lock_guard<std::mutex> l(mu_);
        if (udp_) {
          got_.emplace_back(b, static_cast<std::size_t>(n));
        } else {
          partial.append(b, static_cast<std::size_t>(n));
          for (auto e = partial.find('\n'); e != std::string::npos; e = partial.find('\n')) {
            got_.push_back(partial.substr(0, e));
            partial.erase(0, e + 1);
          }
        }
      }
    }
  }
  bool udp_;
  int fd_ = -1;
  std::uint16_t port_ = 0;
  std::thread th_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mu_;
  std::vector<int> conns_;
  std::vector<std::string> got_;
};

// A ZeroMQ SUB on the daemon's Greta endpoint, counting HEADER and DATA messages.
class GretaSub {
 public:
  explicit GretaSub(const std::string& endpoint) : sub_(ctx_, zmq::socket_type::sub) {
    sub_.set(zmq::sockopt::subscribe, "");
    sub_.set(zmq::sockopt::rcvtimeo, 50);
    sub_.connect(endpoint);
    th_ = std::thread([this] {
      while (!stop_) {
        zmq::message_t m;
        if (!sub_.recv(m)) continue;
        const std::string s = m.to_string();
        (s.rfind("HEADER:", 0) == 0 ? headers : data) += 1;
      }
    });
  }
  ~GretaSub() {
    stop_ = true;
    th_.join();
  }
  std::atomic<std::size_t> headers{0}, data{0};

 private:
  zmq::context_t ctx_;
  zmq::socket_t sub_;
  std::thread th_;
  std::atomic<bool> stop_{false};
};

std::vector<json> json_lines(const std::vector<std::string>& datagrams) {
  std::vector<json> out;
  for (const auto& d : datagrams) out.push_back(json::parse(d, nullptr, false));
  return out;
}

// Prometheus value of the line starting with `name` (with its labels), or -1.
double metric(const std::string& text, const std::string& name) {
  const auto p = text.find("\n" + name + " ");
  return p == std::string::npos ? -1.0 : std::stod(text.substr(p + name.size() + 2));
}

// What one run of behaved showed.
struct DaemonRun {
  json config;
  json healthz;
  int root_status = 0, metrics_status = 0, metrics_with_token = 0, ingest_status = 0, exit_code = -2;
  int audio_status_without_token = 0;
  std::string audio, metrics, log;
  std::vector<json> mic;          // /v1/frames?stream=mic: hello, frames, end
  std::vector<json> seed_frames;  // the frames of 2 s of speech ingested in one WebSocket message
  std::vector<json> udp_out;      // datagrams at udp_out.targets
  std::size_t vmc = 0, asap_connections = 0, asap_lines = 0, zmq_headers = 0, zmq_data = 0;
  std::set<std::string> csv;      // files in csv_out.dir
};

std::string with_token(const std::string& target, const std::string& token) {
  return token.empty() ? target : target + (target.find('?') == std::string::npos ? "?" : "&") + "token=" + token;
}

// 2 s of s16le speech from `offset_s` in one message.
std::vector<std::int16_t> pcm(double offset_s, double seconds) {
  const auto& s = speech();
  std::vector<std::int16_t> out;
  for (std::size_t i = static_cast<std::size_t>(offset_s * 16000); i < static_cast<std::size_t>((offset_s + seconds) * 16000); ++i)
    out.push_back(static_cast<std::int16_t>(std::lrint(s[i] * 32767.0f)));
  return out;
}

// Two UDP ingest streams, udp-7 then udp-8 (started 0.5 s of audio later, while udp-7 goes on),
// 2 s each, faster than real time.
void send_udp_streams(std::uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const auto audio = pcm(2.0, 2.0);
  auto send = [&](std::uint32_t id, std::size_t k) {
    behave::net::UdpAudioHeader h;
    const std::size_t n = audio.size() / 320;
    h.flags = k == 0 ? behave::net::kUdpFlagStart : (k + 1 == n ? behave::net::kUdpFlagEnd : 0);
    h.stream_id = id;
    h.seq = static_cast<std::uint32_t>(k);
    h.sample_rate = 16000;
    h.sample_count = 320;
    h.first_sample = k * 320;
    const auto dg = behave::net::encode_udp_audio(h, reinterpret_cast<const std::uint8_t*>(audio.data() + k * 320), 640);
    ::sendto(fd, dg.data(), dg.size(), 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
    std::this_thread::sleep_for(2ms);
  };
  const std::size_t n = audio.size() / 320;
  for (std::size_t k = 0; k < n + 25; ++k) {
    if (k < n) send(7, k);
    if (k >= 25) send(8, k - 25);
  }
  ::close(fd);
}

struct Probe {
  bool wait_for_release_drops = false;  // poll /metrics until the release queue dropped frames
};

// Starts behaved with `changes` over the test ports and probes it.
DaemonRun run_behaved(const json& changes, const Probe& probe = {}) {
  DaemonRun r;
  const std::uint16_t http = free_port(), zmq_port = free_port(), udp_in = free_port(true);
  Peer udp_out(true), vmc(true), asap(false);
  json c = {{"http", {{"port", http}}},
            {"greta", {{"zmq", {{"endpoint", "tcp://127.0.0.1:" + std::to_string(zmq_port)}}}, {"asap", {{"connect", asap.address()}}}}},
            {"udp_out", {{"targets", {udp_out.address()}}}},
            {"vmc", {{"target", vmc.address()}}},
            {"udp_in", {{"bind", "127.0.0.1:" + std::to_string(udp_in)}}}};
  c.merge_patch(changes);
  r.config = c;
  GretaSub greta("tcp://127.0.0.1:" + std::to_string(zmq_port));
  const std::string token = c.contains("http") && c["http"].contains("token")        ? c["http"]["token"].get<std::string>()
                            : c.contains("http") && c["http"].contains("token_file") ? kFileToken
                                                                                     : "";
  try {
    Daemon d(c.dump(2), 120);
    r.healthz = json::parse(http_get(http, "/healthz").body, nullptr, false);
    r.root_status = http_get(http, "/").status;
    r.metrics_status = http_get(http, "/metrics").status;
    r.metrics_with_token = http_get(http, "/metrics", {{"Authorization", "Bearer " + token}}).status;
    r.ingest_status = upgrade_request(http, with_token("/v1/ingest", token)).status;
    // The source's audio takes the token when one is set (and is refused without it).
    r.audio_status_without_token = http_get(http, "/v1/audio").status;
    const HttpResult audio = http_get(http, with_token("/v1/audio", token));
    r.audio = audio.status == 200 ? audio.body : "";

    // The local stream: until it ends, passes frame 100 or stays inactive for a second.
    WsClient sub;
    if (sub.connect(http, with_token("/v1/frames?stream=mic", token))) {
      const auto deadline = std::chrono::steady_clock::now() + 10s;
      while (std::chrono::steady_clock::now() < deadline) {
        const auto m = sub.read(1.0);
        if (!m) break;
        r.mic.push_back(json::parse(*m, nullptr, false));
        const json& j = r.mic.back();
        if (j.value("type", "") == "end" || j.value("seq", 0) >= 100) break;
      }
    }
    // 2 s of speech in one message: every window of it is due at once.
    if (r.ingest_status == 101) {
      WsClient w;
      if (w.connect(http, with_token("/v1/ingest", token)) &&
          w.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"seed"})") && w.read(5)) {
        const auto speech = pcm(0.0, 2.0);
        w.send_binary(speech.data(), speech.size() * 2);
        w.send_text(R"({"type":"stop"})");
        const auto deadline = std::chrono::steady_clock::now() + 30s;
        while (std::chrono::steady_clock::now() < deadline) {
          const auto m = w.read(5);
          if (!m) break;
          const json j = json::parse(*m, nullptr, false);
          if (j.value("type", "") == "end") break;
          if (j.value("type", "") == "frame") r.seed_frames.push_back(j);
        }
      }
    }
    send_udp_streams(udp_in);
    // udp-8 ends last: its `end` reaches udp_out if that is on; otherwise a bounded wait.
    auto udp8_ended = [&] {
      for (const auto& m : json_lines(udp_out.got()))
        if (m.value("type", "") == "end" && m.value("stream", "") == "udp-8") return true;
      return false;
    };
    eventually(udp8_ended, c["udp_out"].value("enabled", false) ? 15 : 2);
    if (probe.wait_for_release_drops)
      eventually([&] { return metric(http_get(http, "/metrics").body, "behave_frames_dropped_total{output=\"release\"}") > 0; }, 60);
    r.metrics = http_get(http, "/metrics", {{"Authorization", "Bearer " + token}}).body;
    if (c.contains("csv_out") && c["csv_out"].contains("dir")) {
      const std::string dir = c["csv_out"]["dir"];
      eventually([&] {
        std::error_code ec;
        return fs::is_directory(dir, ec) && !fs::is_empty(dir, ec);
      },
                 c["csv_out"].value("openface", false) || c["csv_out"].value("greta25", false) ? 10 : 0.2);
    }
    d.signal(SIGTERM);
    r.exit_code = d.wait();
    r.log = d.log();
  } catch (const std::exception& e) {
    ADD_FAILURE() << e.what();
  }
  r.udp_out = json_lines(udp_out.got());
  r.vmc = vmc.got().size();
  r.asap_connections = asap.accepted();
  r.asap_lines = asap.got().size();
  r.zmq_headers = greta.headers;
  r.zmq_data = greta.data;
  if (c.contains("csv_out") && c["csv_out"].contains("dir")) {
    std::error_code ec;
    if (fs::is_directory(c["csv_out"]["dir"].get<std::string>(), ec))
      for (const auto& e : fs::directory_iterator(c["csv_out"]["dir"].get<std::string>())) r.csv.insert(e.path().filename().string());
  }
  return r;
}

bool any_name(const std::set<std::string>& files, const std::string& prefix, const std::string& suffix) {
  for (const auto& f : files)
    if (f.rfind(prefix, 0) == 0 && f.ends_with(suffix)) return true;
  return false;
}

std::set<std::string> frame_streams(const std::vector<json>& datagrams) {
  std::set<std::string> s;
  for (const auto& m : datagrams)
    if (m.value("type", "") == "frame") s.insert(m.value("stream", ""));
  return s;
}

bool has_end(const std::vector<json>& msgs, const std::string& reason) {
  for (const auto& m : msgs)
    if (m.value("type", "") == "end" && m.value("reason", "") == reason) return true;
  return false;
}

std::int64_t last_seq(const std::vector<json>& msgs) {
  std::int64_t s = -1;
  for (const auto& m : msgs)
    if (m.value("type", "") == "frame") s = std::max<std::int64_t>(s, m.value("seq", -1));
  return s;
}

const json& mic_hello(const DaemonRun& r) {
  static const json none;
  for (const auto& m : r.mic)
    if (m.value("type", "") == "hello") return m;
  return none;
}

bool logged_info(const DaemonRun& r) { return r.log.find("] [info] ") != std::string::npos; }

// ---- The runs -------------------------------------------------------------------------------------

const std::string& csv_dir(const std::string& tag) {
  static std::map<std::string, std::string> dirs;
  if (!dirs.count(tag)) dirs[tag] = temp_dir("effects_csv_" + tag) + "/rec";  // the daemon creates it
  return dirs[tag];
}

// A: every key at its default but the test's ports and peers (and csv_out.dir, without a format).
const DaemonRun& defaults() {
  static const DaemonRun r = run_behaved({{"csv_out", {{"dir", csv_dir("A")}}}});
  return r;
}

// B: the compute, server and output keys.
const DaemonRun& outputs_run() {
  static const DaemonRun r = run_behaved({{"model", "rules"},
                                   {"inference", {{"workers", 3}, {"torch_threads", 2}}},
                                   {"source", {{"mode", "none"}}},
                                   {"http", {{"web_root", ""}, {"token_file", token_file()}}},
                                   {"ws", {{"max_ingest", 0}}},
                                   {"log", {{"level", "warn"}}},
                                   {"udp_out", {{"enabled", true}}},
                                   {"vmc", {{"enabled", true}}},
                                   {"greta", {{"asap", {{"enabled", true}}}, {"zmq", {{"enabled", false}}}}},
                                   {"udp_in", {{"enabled", true}}},
                                   {"csv_out", {{"dir", csv_dir("B")}, {"openface", true}, {"greta25", true}}},
                                   {"outputs", {{"source", "udp-7"}}}});
  return r;
}

// C: a short file played once, a token, the journal, the rules teacher's seed; the push outputs
// follow the default (auto).
const DaemonRun& file_once() {
  static const DaemonRun r = run_behaved({{"model", "rules"},
                                   {"inference", {{"seed", 7}}},
                                   {"source", {{"mode", "file"}, {"file", {{"path", kShort}, {"loop", false}}}}},
                                   {"http", {{"token", kToken}}},
                                   {"log", {{"target", "journal"}}},
                                   {"udp_out", {{"enabled", true}}},
                                   {"udp_in", {{"enabled", true}}}});
  return r;
}

// D: a long file, unpaced (hence not looped).
const DaemonRun& unpaced() {
  Probe p;
  p.wait_for_release_drops = true;
  static const DaemonRun r =
      run_behaved({{"model", "rules"}, {"source", {{"mode", "file"}, {"file", {{"path", long_file()}, {"loop", false}, {"paced", false}}}}}}, p);
  return r;
}

// E: the short file with loop and paced at their defaults.
const DaemonRun& looped_paced() {
  static const DaemonRun r = run_behaved({{"model", "rules"}, {"source", {{"mode", "file"}, {"file", {{"path", kShort}}}}}});
  return r;
}

// F: the bundle again, with single-window inference calls and another fallback file.
const DaemonRun& batch_one() {
  static const DaemonRun r = run_behaved({{"inference", {{"batch_max", 1}}}, {"source", {{"fallback_file", kShort}}}});
  return r;
}

}  // namespace

TEST(ConfigEffectsE2E, ComputeServerAndOutputKeys) {
  const DaemonRun& a = defaults();
  const DaemonRun& b = outputs_run();
  ASSERT_EQ(a.exit_code, 0) << a.log;
  ASSERT_EQ(b.exit_code, 0) << b.log;

  expect_effect("/model", a.healthz.value("model", "") == "models/default" && b.healthz.value("model", "") == "rules",
                "healthz model " + a.healthz.dump() + " / " + b.healthz.dump());
  // Default 0: one worker per core that LibTorch's one thread leaves, i.e. the cores.
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  expect_effect("/inference/workers", a.healthz.value("workers", 0) == cores && b.healthz.value("workers", 0) == 3,
                "healthz workers " + a.healthz.dump() + " / " + b.healthz.dump());
  expect_effect("/inference/torch_threads", a.healthz.value("torch_threads", 0) == 1 && b.healthz.value("torch_threads", 0) == 2,
                "healthz torch_threads " + a.healthz.dump() + " / " + b.healthz.dump());
  expect_effect("/source/mode", mic_hello(a).value("/stream/active"_json_pointer, false) && mic_hello(a).value("/stream/source"_json_pointer, "") == "file" &&
                                    !mic_hello(b).value("/stream/active"_json_pointer, true),
                "by default the fallback file plays as stream mic; with none nothing does: " + mic_hello(a).dump() + " / " +
                    mic_hello(b).dump());
  expect_effect("/http/web_root", a.root_status == 200 && b.root_status == 404,
                "GET / " + std::to_string(a.root_status) + " / " + std::to_string(b.root_status));
  expect_effect("/http/token_file", a.metrics_status == 200 && b.metrics_status == 401 && b.metrics_with_token == 200,
                "GET /metrics without a token " + std::to_string(a.metrics_status) + " / " + std::to_string(b.metrics_status) +
                    ", with the file's token " + std::to_string(b.metrics_with_token));
  expect_effect("/ws/max_ingest", a.ingest_status == 101 && b.ingest_status == 403 && b.healthz.value("status", "") == "ok",
                "behaved starts and /v1/ingest is refused: " + std::to_string(a.ingest_status) + " / " + std::to_string(b.ingest_status));
  expect_effect("/log/level", logged_info(a) && !logged_info(b) && b.log.find("behaved: watch the frames") != std::string::npos,
                "info lines on standard error by default, none at warn:\n" + b.log);
  expect_effect("/udp_out/enabled", a.udp_out.empty() && !frame_streams(b.udp_out).empty(),
                std::to_string(a.udp_out.size()) + " / " + std::to_string(b.udp_out.size()) + " datagrams at the target");
  expect_effect("/vmc/enabled", a.vmc == 0 && b.vmc > 0, std::to_string(a.vmc) + " / " + std::to_string(b.vmc) + " OSC datagrams");
  expect_effect("/greta/asap/enabled", a.asap_connections == 0 && b.asap_connections == 1 && b.asap_lines > 0,
                std::to_string(a.asap_connections) + " / " + std::to_string(b.asap_connections) + " connections, " +
                    std::to_string(b.asap_lines) + " lines");
  expect_effect("/greta/zmq/enabled", a.zmq_headers > 0 && a.zmq_data > 0 && b.zmq_headers + b.zmq_data == 0,
                std::to_string(a.zmq_headers) + "+" + std::to_string(a.zmq_data) + " / " + std::to_string(b.zmq_headers) + "+" +
                    std::to_string(b.zmq_data) + " HEADER+DATA messages");
  expect_effect("/udp_in/enabled",
                metric(a.metrics, "behave_udp_ingest_packets_total{result=\"ok\"}") < 0 &&
                    metric(b.metrics, "behave_udp_ingest_packets_total{result=\"ok\"}") == 200,
                "datagrams taken: " + std::to_string(metric(a.metrics, "behave_udp_ingest_packets_total{result=\"ok\"}")) + " / " +
                    std::to_string(metric(b.metrics, "behave_udp_ingest_packets_total{result=\"ok\"}")));
  expect_effect("/csv_out/dir", a.csv.empty() && !b.csv.empty(), "the recordings are in " + csv_dir("B"));
  expect_effect("/csv_out/openface", !any_name(a.csv, "", ".openface.csv") && any_name(b.csv, "udp-7-", ".openface.csv"),
                "udp-7-<epoch>.openface.csv");
  expect_effect("/csv_out/greta25", !any_name(a.csv, "", ".greta25.csv") && any_name(b.csv, "udp-7-", ".greta25.csv"),
                "udp-7-<epoch>.greta25.csv");
  // outputs.source: udp-8 started after udp-7; auto (run C) follows it, "udp-7" does not.
  const DaemonRun& c = file_once();
  expect_effect("/outputs/source", frame_streams(b.udp_out) == std::set<std::string>{"udp-7"} && frame_streams(c.udp_out).count("udp-8"),
                "streams of the frame datagrams: " + json(frame_streams(b.udp_out)).dump() + " / auto " + json(frame_streams(c.udp_out)).dump());
}

TEST(ConfigEffectsE2E, SourceTokenLogAndFollowedStreamKeys) {
  const DaemonRun& a = defaults();
  const DaemonRun& c = file_once();
  const DaemonRun& d = unpaced();
  const DaemonRun& e = looped_paced();
  ASSERT_EQ(c.exit_code, 0) << c.log;
  const std::string short_wav = read_bytes(kShort), sample_wav = read_bytes(kSample);
  expect_effect("/source/file/path", mic_hello(c).value("/stream/source"_json_pointer, "") == "file" && c.audio == short_wav && a.audio == sample_wav,
                "stream mic plays the file, and GET /v1/audio serves it (the fallback by default)");
  expect_effect("/source/file/loop", has_end(c.mic, "stop") && last_seq(c.mic) == 88 && !has_end(e.mic, "stop") && last_seq(e.mic) >= 100,
                "once: end after frame " + std::to_string(last_seq(c.mic)) + "; looped: frame " + std::to_string(last_seq(e.mic)) +
                    " and no end");
  expect_effect("/http/token",
                a.metrics_status == 200 && c.metrics_status == 401 && c.metrics_with_token == 200 &&
                    a.audio_status_without_token == 200 && c.audio_status_without_token == 401,
                "GET /metrics " + std::to_string(a.metrics_status) + " / " + std::to_string(c.metrics_status) + ", with the token " +
                    std::to_string(c.metrics_with_token) + "; GET /v1/audio without it " +
                    std::to_string(a.audio_status_without_token) + " / " + std::to_string(c.audio_status_without_token));
  expect_effect("/log/target", logged_info(a) && !logged_info(c) && c.log.find("behaved: watch the frames") != std::string::npos,
                "the log left standard error:\n" + c.log);
  ASSERT_EQ(c.seed_frames.size(), 60u);
  ASSERT_EQ(d.seed_frames.size(), 60u);
  ASSERT_EQ(e.seed_frames.size(), 60u);
  expect_effect("/inference/seed", c.seed_frames != d.seed_frames && d.seed_frames == e.seed_frames,
                "the rules teacher's frames for the same speech: seed 7 differs from the default, and two runs at the default agree");
}

TEST(ConfigEffectsE2E, UnpacedFile) {
  const DaemonRun& d = unpaced();
  const DaemonRun& e = looped_paced();
  ASSERT_EQ(d.exit_code, 0) << d.log;
  const double dropped = metric(d.metrics, "behave_frames_dropped_total{output=\"release\"}");
  expect_effect("/source/file/paced", dropped > 0 && metric(e.metrics, "behave_frames_dropped_total{output=\"release\"}") < 0,
                "the unpaced 99 s file ran more than the 60 s release queue ahead (" + std::to_string(dropped) +
                    " frames dropped); paced, nothing waits that long");
}

TEST(ConfigEffectsE2E, BatchAndFallbackKeys) {
  const DaemonRun& a = defaults();
  const DaemonRun& f = batch_one();
  ASSERT_EQ(f.exit_code, 0) << f.log;
  const double calls_a = metric(a.metrics, "behave_inference_seconds_count"), windows_a = metric(a.metrics, "behave_windows_total");
  const double calls_f = metric(f.metrics, "behave_inference_seconds_count"), windows_f = metric(f.metrics, "behave_windows_total");
  expect_effect("/inference/batch_max", calls_a > 0 && calls_a < windows_a && calls_f > 0 && calls_f == windows_f,
                "inference calls / windows: " + std::to_string(calls_a) + " / " + std::to_string(windows_a) + " by default, " +
                    std::to_string(calls_f) + " / " + std::to_string(windows_f) + " with batch_max 1");
  expect_effect("/source/fallback_file",
                a.audio == read_bytes(kSample) && f.audio == read_bytes(kShort) && mic_hello(f).value("/stream/active"_json_pointer, false),
                "mode auto without a microphone plays the fallback file (GET /v1/audio serves it)");
}

// No audio device here: the microphone cannot be opened whatever the keys say. What is real: with
// source.mode mic behaved exits at start with the audio source status, and the message names the device it looked for.
TEST(ConfigEffectsE2E, MicrophoneKeysWithoutADevice) {
  const std::string dir = temp_dir("effects_mic");
  auto start = [&](const json& mic) {
    json c = {{"model", "rules"},
              {"http", {{"port", free_port()}}},
              {"greta", {{"zmq", {{"endpoint", "tcp://127.0.0.1:" + std::to_string(free_port())}}}}},
              {"source", {{"mode", "mic"}, {"mic", mic}}}};
    std::ofstream(dir + "/mic.json") << c.dump();
    return run_program("behaved", {"--config", dir + "/mic.json"}, 60);
  };
  const RunResult a = start(json::object()), b = start({{"device", "behave-no-such-device"}});
  EXPECT_EQ(a.exit_code, 5) << a.err;  // the audio source status (behaved --help)
  EXPECT_EQ(b.exit_code, 5) << b.err;
  expect_effect("/source/mic/device",
                a.err.find("no default input device") != std::string::npos &&
                    b.err.find("no input device matches \"behave-no-such-device\"") != std::string::npos,
                "the start-up error names the device looked for:\n" + a.err + "\n" + b.err);
  fs::remove_all(dir);
}

// shutdown.drain_s: with one WebSocket ingest stream open and silent, SIGTERM ends it at once with
// drain_s 0 and only after drain_s with 1.5 (the time to its `end`); both with reason shutdown,
// and both daemons exit 0.
TEST(ConfigEffectsE2E, ShutdownDrainKey) {
  const auto run = [](double drain_s, double& took, std::string& reason) {
    const std::uint16_t http = free_port();
    const json cfg = {{"model", "rules"},
                      {"http", {{"port", http}}},
                      {"greta", {{"zmq", {{"enabled", false}}}}},
                      {"source", {{"mode", "none"}}},
                      {"shutdown", {{"drain_s", drain_s}}}};
    Daemon d(cfg.dump());
    WsClient ws;
    ASSERT_TRUE(ws.connect(http, "/v1/ingest?stream=open")) << ws.error();
    ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
    ASSERT_EQ(json::parse(ws.read(5).value_or("{}")).value("type", ""), "hello");
    const auto t0 = std::chrono::steady_clock::now();
    d.signal(SIGTERM);
    for (auto m = ws.read(10); m; m = ws.read(10)) {
      const json j = json::parse(*m, nullptr, false);
      if (j.value("type", "") == "end") {
        reason = j.value("reason", "");
        took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        break;
      }
    }
    ws.close();
    ASSERT_EQ(d.wait(15), 0) << d.log();
  };
  double t_zero = 0, t_drain = 0;
  std::string r_zero, r_drain;
  run(0.0, t_zero, r_zero);
  run(1.5, t_drain, r_drain);
  expect_effect("/shutdown/drain_s", t_zero < 1.0 && t_drain >= 1.5 && t_drain < 3.0 && r_zero == "shutdown" && r_drain == "shutdown",
                "SIGTERM to the stream's end: " + std::to_string(t_zero) + " s with drain_s 0, " +
                    std::to_string(t_drain) + " s with 1.5 (ends: " + r_zero + ", " + r_drain + ")");
}

// conversation.*: one daemon with every key changed (enabled aside), one with enabled false.
TEST(ConfigEffectsE2E, ConversationKeys) {
  struct Key {
    const char* pointer;
    const char* name;
    double value;
  };
  const std::vector<Key> style = {{"/conversation/style/oac", "oac", 0.5},        {"/conversation/style/spc", "spc", 0.5},
                                  {"/conversation/style/tmp", "tmp", 0.5},        {"/conversation/style/fld", "fld", 0.5},
                                  {"/conversation/style/pwr", "pwr", 0.5},        {"/conversation/style/rep", "rep", 0.5},
                                  {"/conversation/style/head", "head", 0.5},      {"/conversation/style/gaze", "gaze", 1.5},
                                  {"/conversation/style/eyebrows", "eyebrows", 0.25}, {"/conversation/style/mouth", "mouth", 0.25},
                                  {"/conversation/style/blink", "blink", 0.25}};
  json st = json::object();
  for (const auto& k : style) st[k.name] = k.value;
  auto run = [](const json& conversation, json& agent_hello, json& user_hello, json& agent_frame, bool& user_frames) {
    const std::uint16_t http = free_port();
    const json cfg = {{"model", "rules"},
                      {"http", {{"port", http}}},
                      {"greta", {{"zmq", {{"enabled", false}}}}},
                      {"source", {{"mode", "none"}}},
                      {"shutdown", {{"drain_s", 0}}},
                      {"conversation", conversation}};
    Daemon d(cfg.dump());
    WsClient user, agent;
    ASSERT_TRUE(user.connect(http, "/v1/ingest?stream=user")) << user.error();
    ASSERT_TRUE(user.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
    user_hello = json::parse(user.read(5).value_or("{}"));
    ASSERT_TRUE(agent.connect(http, "/v1/ingest?stream=agent")) << agent.error();
    ASSERT_TRUE(agent.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
    agent_hello = json::parse(agent.read(5).value_or("{}"));
    const std::vector<std::int16_t> pcm(16000, 0);
    ASSERT_TRUE(user.send_binary(pcm.data(), pcm.size() * 2));
    ASSERT_TRUE(agent.send_binary(pcm.data(), pcm.size() * 2));
    ASSERT_TRUE(user.send_text(R"({"type":"stop"})"));
    ASSERT_TRUE(agent.send_text(R"({"type":"stop"})"));
    user_frames = false;
    for (auto m = user.read(10); m; m = user.read(10)) {
      const json j = json::parse(*m);
      user_frames = user_frames || j.value("type", "") == "frame";
      if (j.value("type", "") == "end") break;
    }
    for (auto m = agent.read(10); m; m = agent.read(10)) {
      const json j = json::parse(*m);
      if (j.value("type", "") == "frame") {
        agent_frame = j;
        break;
      }
    }
    d.signal(SIGTERM);
    EXPECT_EQ(d.wait(15), 0) << d.log();
  };
  json ah, uh, af, ah0, uh0, af0;
  bool uf = true, uf0 = false;
  run({{"partner", "user"}, {"partner_streams", {"user"}}, {"style", st}}, ah, uh, af, uf);
  run({{"enabled", false}}, ah0, uh0, af0, uf0);
  expect_effect("/conversation/enabled", !af0.contains("mode") && !af0.contains("style") && !ah0["stream"].contains("role") &&
                                             af.value("mode", "") == "idle",
                "frames with it: mode " + af.value("mode", "?") + "; without: " + af0.dump().substr(0, 80));
  expect_effect("/conversation/partner", ah["stream"].value("partner", "") == "user", ah.dump().substr(0, 300));
  expect_effect("/conversation/partner_streams", uh["stream"].value("role", "") == "partner" && !uf && uf0,
                "user's hello " + uh.dump().substr(0, 300));
  for (const auto& k : style)
    expect_effect(k.pointer, ah["style"].value(k.name, -9.0) == k.value && af["style"].value(k.name, -9.0) == k.value,
                  "hello style " + ah["style"].dump() + ", first frame's " + af["style"].dump());
}
