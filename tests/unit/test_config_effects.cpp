// Every configuration key has an effect: a registry {JSON pointer of the key → a check}. Each
// check reads two configurations through parse_config — the key's prerequisites only (`needs`,
// e.g. filter: one_euro for a one_euro parameter) and the same with the key changed — and runs the
// module that consumes the key on both: the observable behaviour must differ. Keys that only the
// daemon executable reads name the test of tests/e2e/test_config_effects_e2e.cpp that checks
// them on the real behaved; keys whose effect this machine cannot show (no audio device) say why
// and check the closest real thing. The guard test fails when a key of daemon_schema() has no
// entry, so a new key cannot be added without its effect test.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <nlohmann/json.hpp>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include "behave/config/daemon_config.hpp"
#include "behave/core/behaviour_source.hpp"
#include "behave/core/model.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/style.hpp"
#include "behave/net/greta_asap.hpp"
#include "behave/net/greta_zmq.hpp"
#include "behave/net/http_server.hpp"
#include "behave/net/udp_audio.hpp"
#include "behave/net/udp_frames.hpp"
#include "behave/net/udp_ingest.hpp"
#include "behave/net/vmc.hpp"
#include "daemon.hpp"
#include "wav.hpp"
#include "ws_client.hpp"

using namespace behave;
using config::DaemonConfig;
using nlohmann::json;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

namespace {

const std::string kSrc = "effects.json";
const std::string kE2eFile = std::string(BEHAVE_SOURCE_DIR) + "/tests/e2e/test_config_effects_e2e.cpp";

using Check = std::function<void(const DaemonConfig& base, const DaemonConfig& changed)>;

// One key: the value it is set to, the keys it needs (JSON pointer → value, set in both
// configurations), and either a check, or the e2e test that checks it, or both.
struct Entry {
  json value;
  json needs = json::object();
  Check check;             // runs the consumer on both configurations
  std::string e2e;         // the ConfigEffectsE2E test that checks the key on the real daemon
  std::string unobservable;  // why this machine cannot show the effect ("" = it can)
  std::string note;        // what the check shows, for the reader of a failure
};

// ---- Small helpers ---------------------------------------------------------------------------

json with(json doc, const std::string& pointer, const json& value) {
  doc[json::json_pointer(pointer)] = value;
  return doc;
}

json document(const json& needs) {
  json doc = json::object();
  for (auto it = needs.begin(); it != needs.end(); ++it) doc = with(doc, it.key(), it.value());
  return doc;
}

std::string pointer_of(const core::schema::Path& p) {
  std::string s;
  for (const auto& k : p) s += "/" + k;
  return s;
}

bool eventually(const std::function<bool()>& pred, double timeout_s = 5) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!pred()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(5ms);
  }
  return true;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// A UDP socket on 127.0.0.1 (an ephemeral port) that the tests receive datagrams on.
class UdpReceiver {
 public:
  UdpReceiver() {
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t n = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n);
    port_ = ntohs(a.sin_port);
  }
  ~UdpReceiver() { ::close(fd_); }
  std::uint16_t port() const { return port_; }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  std::optional<std::string> receive(double timeout_s) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout_s * 1000)) != 1) return std::nullopt;
    std::string b(65536, '\0');
    const ssize_t n = ::recv(fd_, b.data(), b.size(), 0);
    if (n < 0) return std::nullopt;
    b.resize(static_cast<std::size_t>(n));
    return b;
  }

 private:
  int fd_ = -1;
  std::uint16_t port_ = 0;
};

// A TCP connection to ip:port, or -1.
int tcp_connect(const std::string& ip, std::uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  ::inet_pton(AF_INET, ip.c_str(), &a.sin_addr);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool accepts_on(const std::string& ip, std::uint16_t port) {
  const int fd = tcp_connect(ip, port);
  if (fd >= 0) ::close(fd);
  return fd >= 0;
}

// A TCP listener on 127.0.0.1:port (0 = ephemeral).
class TcpListener {
 public:
  explicit TcpListener(std::uint16_t port = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const int one = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    ok_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 && ::listen(fd_, 8) == 0;
    socklen_t n = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n);
    port_ = ntohs(a.sin_port);
  }
  ~TcpListener() {
    for (int c : clients_) ::close(c);
    ::close(fd_);
  }
  bool ok() const { return ok_; }
  std::uint16_t port() const { return port_; }
  bool accept_within(double timeout_s) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout_s * 1000)) != 1) return false;
    const int c = ::accept(fd_, nullptr, nullptr);
    if (c >= 0) clients_.push_back(c);
    return c >= 0;
  }

 private:
  int fd_ = -1;
  bool ok_ = false;
  std::uint16_t port_ = 0;
  std::vector<int> clients_;
};

std::size_t thread_count() {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator("/proc/self/task")) ++n;
  return n;
}

// An io_context run by its own thread for the sinks that post to one.
struct IoThread {
  boost::asio::io_context io;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> guard = boost::asio::make_work_guard(io);
  std::thread th{[this] { io.run(); }};
  ~IoThread() {
    guard.reset();
    io.stop();
    th.join();
  }
};

// A behaviour frame whose every channel is distinct: gaze up and to the side, the head turned,
// AUs at 0.5 … 4.5.
core::BehaviourFrame busy_frame() {
  core::BehaviourFrame f;
  f.seq = 3;
  const float g[8] = {0.2f, -0.3f, -0.93f, 0.25f, -0.3f, -0.92f, 0.2f, -0.3f};
  for (int i = 0; i < 8; ++i) f.v[std::size_t(i)] = g[i];
  f.v[8] = 0.1f, f.v[9] = -0.2f, f.v[10] = 0.05f;
  for (int a = 0; a < core::kNumAu; ++a) f.v[std::size_t(11 + a)] = 0.5f + 0.25f * static_cast<float>(a);
  return f;
}

// ---- smoothing.*: a known signal through core::CausalSmoother --------------------------------

constexpr std::size_t kAu45 = core::kNumOutputs - 1;

// Steps, ramps and a fast wobble on every channel; AU45 sits between the two blink thresholds
// (absolute 1.2, midrange 2.5) for 100 frames, then above both.
float signal(int t, std::size_t c) {
  if (c == kAu45) return t < 100 ? 2.0f : 3.0f;
  const double period = 4.0 + static_cast<double>(c % 5);
  return static_cast<float>((t >= 40 ? 1.0 : 0.0) + 0.4 * std::sin(2 * M_PI * t / period) + 0.01 * t);
}

std::vector<core::BehaviourVec> smooth(const core::CausalSmoothing& s) {
  core::CausalSmoother sm(s);
  std::vector<core::BehaviourVec> out;
  core::BehaviourVec in{}, o{};
  for (int t = 0; t < 300; ++t) {
    for (std::size_t c = 0; c < core::kNumOutputs; ++c) in[c] = signal(t, c);
    if (sm.push(in, o)) out.push_back(o);
  }
  for (const auto& f : sm.flush()) out.push_back(f);
  return out;
}

// The channels of one group (or AU45 for "blink"), frame by frame.
std::vector<float> group_trace(const std::vector<core::BehaviourVec>& frames, core::SmoothGroup g) {
  std::vector<float> v;
  for (const auto& f : frames)
    for (std::size_t c = 0; c < core::kNumOutputs; ++c)
      if (core::smooth_group_of(c) == g) v.push_back(f[c]);
  return v;
}

Check smoothing_differs(core::SmoothGroup g) {
  return [g](const DaemonConfig& base, const DaemonConfig& changed) {
    const auto a = group_trace(smooth(base.smoothing), g), b = group_trace(smooth(changed.smoothing), g);
    ASSERT_FALSE(a.empty());
    EXPECT_TRUE(a != b) << "the " << core::smooth_group_name(g) << " channels came out of CausalSmoother unchanged";
  };
}

// ---- inference.hop_frames, lookahead_ms, weights: a stub windowed source -----------------------

constexpr int T = core::kWindowFrames;

// Predicts a distinct value for every (window, channel, position), as tests/unit/test_stream.cpp.
class StubSource final : public core::WindowedSource {
 public:
  StubSource(const core::WindowOptions& o, const core::Normaliser& n) : WindowedSource(T, o, n) {}
  std::string name() const override { return "stub"; }
  void run_windows(const float*, int batch, float* y, const std::uint64_t* idx) const override {
    for (int b = 0; b < batch; ++b)
      for (int c = 0; c < core::kNumOutputs; ++c)
        for (int p = 0; p < T; ++p)
          y[(std::size_t(b) * core::kNumOutputs + std::size_t(c)) * T + std::size_t(p)] =
              static_cast<float>((static_cast<double>((idx[b] * 131 + std::uint64_t(p) * 7 + std::uint64_t(c) * 3) % 997) + 0.5) / 997.0);
  }
};

core::Normaliser stub_normaliser() {
  std::array<std::array<double, 2>, core::kNumInputs> in{};
  std::array<std::array<double, 2>, core::kNumOutputs> out{};
  for (auto& r : in) r = {-2.0, 30.0};
  for (auto& r : out) r = {-1.0, 1.0};
  return core::Normaliser::from_ranges(in, out, core::FeatureVec{});
}

std::vector<core::FeatureVec> random_features(int n) {
  std::mt19937 gen(5);
  std::uniform_real_distribution<float> u(0.f, 25.f);
  std::vector<core::FeatureVec> f(static_cast<std::size_t>(n));
  for (auto& a : f)
    for (auto& v : a) v = u(gen);
  return f;
}

// Every frame of `feats` through the source's stitcher, windows in batches of 4.
std::vector<core::BehaviourVec> stitch(const core::BehaviourSource& src, const std::vector<core::FeatureVec>& feats) {
  auto s = src.open();
  for (const auto& f : feats) s->push(f);
  s->finish();
  core::run_due_windows(*s, src, 4);
  std::vector<core::BehaviourVec> out;
  s->pull(out);
  return out;
}

Check windows_differ() {
  return [](const DaemonConfig& base, const DaemonConfig& changed) {
    const auto feats = random_features(100);
    const auto n = stub_normaliser();
    const auto a = stitch(StubSource(base.windows, n), feats), b = stitch(StubSource(changed.windows, n), feats);
    ASSERT_EQ(a.size(), feats.size());
    ASSERT_EQ(b.size(), feats.size());
    EXPECT_TRUE(a != b) << "the stitched frames are the same";
  };
}

// ---- inference.stochastic, seed: the bundled network through core::ModelSource -----------------

// The shipped bundle was trained with dropout 0, so its dropout mode is its eval mode (ModelSource
// refuses it). A copy whose manifest declares dropout 0.3 has the same weights and active dropout.
const core::Model& dropout_model() {
  static const core::Model m = [] {
    const fs::path dir = fs::path(test::temp_dir("effects_model")) / "bundle";
    fs::copy(std::string(BEHAVE_SOURCE_DIR) + "/models/default", dir, fs::copy_options::recursive);
    json manifest = json::parse(read_text((dir / "manifest.json").string()));
    manifest["architecture"]["dropout"] = 0.3;
    std::ofstream(dir / "manifest.json") << manifest.dump(2);
    return core::Model::load(dir.string());
  }();
  return m;
}

Check model_output_differs() {
  return [](const DaemonConfig& base, const DaemonConfig& changed) {
    const auto feats = random_features(40);
    const auto a = stitch(core::ModelSource(dropout_model(), base.windows, base.inference), feats);
    const auto b = stitch(core::ModelSource(dropout_model(), changed.windows, changed.inference), feats);
    ASSERT_EQ(a.size(), feats.size());
    EXPECT_TRUE(a != b) << "ModelSource gave the same frames";
  };
}

// ---- http.*, ws.*: net::HttpServer with a minimal daemon behind it -----------------------------

struct Handler : net::ServerHandler {
  net::HttpServer* server = nullptr;
  std::mutex mu;
  std::vector<std::string> stops;
  std::size_t audio = 0;
  std::atomic<double> buffered{0};

  std::string healthz(int& status) override {
    status = 200;
    return R"({"status":"ok"})";
  }
  std::string metrics_text() override { return ""; }
  std::string inactive_hello(const std::string& id) override {
    return json{{"type", "hello"}, {"stream", {{"id", id}, {"epoch", 0}, {"active", false}}}}.dump();
  }
  std::string ingest_start(std::uint64_t, const net::IngestStart& s, std::string&) override {
    server->stream_hello(s.stream_id, json{{"type", "hello"}, {"stream", {{"id", s.stream_id}, {"epoch", 1}, {"active", true}}}}.dump(),
                         true);
    return "";
  }
  double ingest_audio(std::uint64_t, const float*, std::size_t) override {
    std::lock_guard<std::mutex> l(mu);
    ++audio;
    return buffered.load();
  }
  double buffered_seconds(std::uint64_t) override { return buffered.load(); }
  void ingest_stop(std::uint64_t, const std::string& reason) override {
    std::lock_guard<std::mutex> l(mu);
    stops.push_back(reason);
  }
  std::size_t audio_messages() {
    std::lock_guard<std::mutex> l(mu);
    return audio;
  }
  std::size_t stop_count() {
    std::lock_guard<std::mutex> l(mu);
    return stops.size();
  }
};

// The server the daemon would run for `c` (its http options, the token in effect), on an
// ephemeral port unless keep_port; a relative web_root is taken from the project root, where the
// daemon runs.
struct Server {
  Handler handler;
  std::unique_ptr<net::HttpServer> server;
  explicit Server(const DaemonConfig& c, bool keep_port = false) {
    net::HttpServerOptions o = c.http;
    if (!keep_port) o.port = 0;
    if (!o.web_root.empty() && fs::path(o.web_root).is_relative()) o.web_root = std::string(BEHAVE_SOURCE_DIR) + "/" + o.web_root;
    o.shutdown_grace_s = 0.3;
    server = std::make_unique<net::HttpServer>(o, handler);
    handler.server = server.get();
    server->start();
  }
  std::uint16_t port() const { return server->port(); }
};

json read_json(test::WsClient& c, double timeout_s = 5) {
  const auto m = c.read(timeout_s);
  return m ? json::parse(*m, nullptr, false) : json();
}

// Starts an ingest stream on a fresh connection; false if the hello did not come.
bool start_ingest(test::WsClient& c, std::uint16_t port) {
  return c.connect(port, "/v1/ingest") && c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"s"})") &&
         read_json(c).value("type", "") == "hello";
}

// A raw WebSocket subscriber that never answers a ping: until timeout_s, the peer closing, or
// `enough` ping frames (opcode 9).
struct RawSubscriber {
  int pings = 0;
  bool closed = false;
};
RawSubscriber raw_subscriber(std::uint16_t port, double timeout_s, int enough) {
  RawSubscriber r;
  const int fd = tcp_connect("127.0.0.1", port);
  if (fd < 0) return r;
  const std::string req =
      "GET /v1/frames HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
  (void)!::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  std::string buf;
  bool upgraded = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (r.pings < enough && std::chrono::steady_clock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) != 1) continue;
    char b[4096];
    const ssize_t n = ::recv(fd, b, sizeof b, 0);
    if (n <= 0) {
      r.closed = true;
      break;
    }
    buf.append(b, static_cast<std::size_t>(n));
    if (!upgraded) {
      const auto e = buf.find("\r\n\r\n");
      if (e == std::string::npos) continue;
      upgraded = buf.rfind("HTTP/1.1 101", 0) == 0;
      if (!upgraded) break;
      buf.erase(0, e + 4);
    }
    for (;;) {  // server frames are unmasked: FIN/opcode, length (7, 16 or 64 bits), payload
      if (buf.size() < 2) break;
      std::size_t len = static_cast<unsigned char>(buf[1]) & 0x7f, head = 2;
      if (len == 126) {
        if (buf.size() < 4) break;
        len = (std::size_t(static_cast<unsigned char>(buf[2])) << 8) | static_cast<unsigned char>(buf[3]);
        head = 4;
      } else if (len == 127) {
        if (buf.size() < 10) break;
        len = 0;
        for (int i = 0; i < 8; ++i) len = (len << 8) | static_cast<unsigned char>(buf[std::size_t(2 + i)]);
        head = 10;
      }
      if (buf.size() < head + len) break;
      if ((static_cast<unsigned char>(buf[0]) & 0x0f) == 9) ++r.pings;
      buf.erase(0, head + len);
    }
  }
  ::close(fd);
  return r;
}

// ---- udp_in.*: the ingest state machine with the time passed in --------------------------------

struct IngestLog {
  std::vector<std::string> starts, ends;
  std::size_t samples = 0;
  net::UdpIngestCallbacks callbacks() {
    net::UdpIngestCallbacks cb;
    cb.on_start = [this](const std::string& s, std::uint64_t, std::uint32_t) { starts.push_back(s); };
    cb.on_audio = [this](const std::string&, const float*, std::size_t n) { samples += n; };
    cb.on_end = [this](const std::string& s, const std::string& r) { ends.push_back(s + ":" + r); };
    return cb;
  }
};

std::vector<std::uint8_t> packet(std::uint32_t stream, std::uint32_t seq, std::uint64_t first, std::uint8_t flags = 0) {
  net::UdpAudioHeader h;
  h.flags = flags;
  h.stream_id = stream;
  h.seq = seq;
  h.sample_rate = 16000;
  h.sample_count = 320;
  h.first_sample = first;
  std::vector<std::uint8_t> pcm(640, 0);
  return net::encode_udp_audio(h, pcm.data(), pcm.size());
}

// Feeds the scenario to an engine built from `c` and returns what it delivered.
IngestLog run_ingest(const net::UdpIngestConfig& c,
                     const std::function<void(net::UdpIngestEngine&, net::UdpIngestEngine::Clock::time_point)>& scenario) {
  IngestLog log;
  net::UdpIngestEngine e(c, log.callbacks());
  scenario(e, net::UdpIngestEngine::Clock::time_point{} + 100s);
  return log;
}

// ---- The registry --------------------------------------------------------------------------------

std::map<std::string, Entry> build_registry() {
  std::map<std::string, Entry> r;
  auto add = [&](const std::string& pointer, Entry e) { r[pointer] = std::move(e); };
  auto e2e = [&](const std::string& pointer, json value, const std::string& test, const std::string& note,
                 json needs = json::object()) {
    Entry e;
    e.value = std::move(value);
    e.needs = std::move(needs);
    e.e2e = test;
    e.note = note;
    r[pointer] = std::move(e);
  };

  // model, inference.*
  e2e("/model", "rules", "ComputeServerAndOutputKeys", "/healthz and every hello name the rules teacher instead of the bundle");
  add("/inference/stochastic",
      {"dropout", json::object(), model_output_differs(),
       "",
       "",
       "core::ModelSource on a copy of the bundle that declares dropout 0.3: dropout mode gives other frames than eval "
       "mode (the shipped bundle, trained with dropout 0, refuses dropout mode: see test DropoutModeNeedsABundleWithDropout)"});
  add("/inference/seed",
      {7, {{"/inference/stochastic", "dropout"}}, model_output_differs(), "SourceTokenLogAndFollowedStreamKeys", "",
       "needs stochastic: dropout for a bundle (core::ModelSource: another seed, other frames); the rules teacher takes it "
       "whatever the mode (behaved, e2e)"});
  e2e("/inference/workers", 3, "ComputeServerAndOutputKeys", "/healthz reports the worker threads");
  e2e("/inference/torch_threads", 2, "ComputeServerAndOutputKeys", "/healthz reports LibTorch's intra-op threads");
  e2e("/inference/batch_max", 1, "BatchAndFallbackKeys",
      "/metrics: with 1, as many inference calls as windows; by default a burst of audio is run in fewer calls");
  add("/inference/hop_frames", {6, json::object(), windows_differ(), "", "", "core::WindowedSource (stub): another window grid"});
  add("/inference/lookahead_ms",
      {300, json::object(), windows_differ(), "", "", "core::WindowedSource (stub): frames wait for and average later windows"});
  add("/inference/weights",
      {"hann", {{"/inference/lookahead_ms", 300}}, windows_differ(), "", "",
       "needs lookahead_ms > 0 (with 0 a frame is final in one window only, so there is nothing to weight)"});

  // smoothing.*
  add("/smoothing/mode", {"none", json::object(), smoothing_differs(core::SmoothGroup::head), "", "", "CausalSmoother: no filter"});
  add("/smoothing/align", {true, json::object(), smoothing_differs(core::SmoothGroup::head), "", "",
                           "CausalSmoother: the head's frames come out 3 frames later, their filter's lag aligned"});
  const std::pair<const char*, core::SmoothGroup> groups[] = {{"head", core::SmoothGroup::head},
                                                              {"gaze", core::SmoothGroup::gaze},
                                                              {"eyebrows", core::SmoothGroup::eyebrows},
                                                              {"mouth", core::SmoothGroup::mouth},
                                                              {"face", core::SmoothGroup::face}};
  for (const auto& [name, g] : groups) {
    const std::string p = std::string("/smoothing/") + name + "/";
    const Check differs = smoothing_differs(g);
    add(p + "filter", {"one_euro", json::object(), differs, "", "", "CausalSmoother: another filter on the group's channels"});
    add(p + "cutoff_hz", {5.5, {{p + "filter", "butter2"}}, differs, "", "", "needs filter: butter2"});
    add(p + "min_cutoff_hz", {4.0, {{p + "filter", "one_euro"}}, differs, "", "", "needs filter: one_euro"});
    add(p + "beta", {0.5, {{p + "filter", "one_euro"}}, differs, "", "", "needs filter: one_euro (the signal moves)"});
    add(p + "d_cutoff_hz", {5.0, {{p + "filter", "one_euro"}, {p + "beta", 0.5}}, differs, "", "",
                            "needs filter: one_euro and beta > 0 (with beta 0 the speed estimate is not used)"});
    add(p + "window", {15, {{p + "filter", "sg_causal"}}, differs, "", "", "needs filter: sg_causal"});
    add(p + "order", {3, {{p + "filter", "sg_causal"}}, differs, "", "", "needs filter: sg_causal"});
    add(p + "delay_frames", {1, {{p + "filter", "sg_causal"}}, differs, "", "", "needs filter: sg_causal"});
  }
  const Check blink = smoothing_differs(core::SmoothGroup::blink);
  add("/smoothing/blink/enabled", {false, json::object(), blink, "", "", "AU45 passes through instead of becoming blinks"});
  add("/smoothing/blink/threshold_mode",
      {"absolute", json::object(), blink, "", "", "AU45 = 2.0 starts blinks above the absolute 1.2, not the midrange 2.5"});
  add("/smoothing/blink/threshold",
      {2.2, {{"/smoothing/blink/threshold_mode", "absolute"}}, blink, "", "", "needs threshold_mode: absolute"});
  add("/smoothing/blink/refractory_frames", {10, json::object(), blink, "", "", "AU45 held above the threshold blinks more often"});
  add("/smoothing/blink/peak", {3.0, json::object(), blink, "", "", "the blinks' middle frame"});
  add("/smoothing/blink/shoulder", {1.0, json::object(), blink, "", "", "the frames either side of a blink"});

  // source.*
  e2e("/source/mode", "none", "ComputeServerAndOutputKeys", "nothing plays: the local stream mic is inactive (by default the fallback file plays)");
  const std::string no_device =
      "needs an audio input device; this machine has none (PortAudio finds no input), so auto falls back to the file "
      "whatever the microphone keys say";
  add("/source/mic/enabled",
      {false, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         EXPECT_NE(config::describe_binds(base).find("mic (default input device) if present"), std::string::npos);
         EXPECT_EQ(config::describe_binds(changed).find("mic (default input device)"), std::string::npos)
             << config::describe_binds(changed);
       },
       "", no_device, "closest real: the audio source that --check-config describes no longer tries the microphone"});
  add("/source/mic/device",
      {"behave-no-such-device", json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         EXPECT_EQ(config::describe_binds(base).find("behave-no-such-device"), std::string::npos);
         EXPECT_NE(config::describe_binds(changed).find("mic (behave-no-such-device)"), std::string::npos)
             << config::describe_binds(changed);
       },
       "MicrophoneKeysWithoutADevice", no_device,
       "closest real: --check-config names the device, and behaved with source.mode mic exits naming it (e2e)"});
  const std::string mic_only = no_device + "; used only when a device is open (rate negotiation, reopening a lost device)";
  auto mic_reaches = [](const DaemonConfig& base, const DaemonConfig& changed) {
    EXPECT_FALSE(base.source.mic == changed.source.mic) << "the MicConfig behaved hands to its MicSource is the same";
  };
  add("/source/mic/sample_rate",
      {48000, json::object(), mic_reaches, "", mic_only, "closest real: the value reaches the MicConfig that behaved's MicSource gets"});
  add("/source/mic/reopen_backoff_s",
      {0.4, json::object(), mic_reaches, "", mic_only, "closest real: the value reaches the MicConfig that behaved's MicSource gets"});
  add("/source/mic/reopen_backoff_max_s",
      {60.0, json::object(), mic_reaches, "", mic_only, "closest real: the value reaches the MicConfig that behaved's MicSource gets"});
  const std::string x3 = std::string(BEHAVE_SOURCE_DIR) + "/tests/data/libri_0880.wav";
  e2e("/source/file/path", x3, "SourceTokenLogAndFollowedStreamKeys", "the file plays as stream mic and GET /v1/audio serves it");
  e2e("/source/file/loop", false, "SourceTokenLogAndFollowedStreamKeys",
      "the stream ends (reason stop) after the file; looped (LoopedPacedFile) it goes on past the file's end");
  e2e("/source/file/paced", false, "UnpacedFile",
      "needs loop: false; an unpaced 99 s file is computed far ahead of its release (frames dropped from the release "
      "queue), a paced one never is",
      {{"/source/file/loop", false}});
  e2e("/source/fallback_file", x3, "BatchAndFallbackKeys", "mode auto without a microphone plays that file (GET /v1/audio serves it)");

  // http.*, ws.*
  add("/http/bind",
      {"127.0.0.2", json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         EXPECT_TRUE(accepts_on("127.0.0.1", a.port()));
         EXPECT_FALSE(accepts_on("127.0.0.2", a.port()));
         EXPECT_TRUE(accepts_on("127.0.0.2", b.port()));
         EXPECT_FALSE(accepts_on("127.0.0.1", b.port()));
       },
       "", "", "net::HttpServer listens on the address"});
  add("/http/port",
      {test::free_port(), json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         EXPECT_EQ(base.http.port, 8765) << "the default port (not started here: another process may own it)";
         Server b(changed, true);
         EXPECT_EQ(b.port(), changed.http.port);
         EXPECT_EQ(test::http_get(b.port(), "/healthz").status, 200);
       },
       "", "", "net::HttpServer listens on the port"});
  add("/http/web_root",
      {"", json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         const auto page = test::http_get(a.port(), "/");
         EXPECT_EQ(page.status, 200);
         EXPECT_NE(page.body.find("viewer"), std::string::npos);
         EXPECT_EQ(test::http_get(b.port(), "/").status, 404);
       },
       "ComputeServerAndOutputKeys", "", "net::HttpServer: the viewer from web/ by default, none with \"\""});
  add("/http/io_threads",
      {3, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         auto started = [](const DaemonConfig& c) {
           // A thread started and joined first: sanitizer runtimes (TSan) start a helper thread of
           // their own at a process's first thread creation, which is not the server's.
           std::thread([] {}).join();
           const std::size_t before = thread_count();
           Server s(c);
           return thread_count() - before;
         };
         const std::size_t a = started(base), b = started(changed);
         EXPECT_EQ(b, a + 2) << "threads the server started: " << a << " by default, " << b << " with io_threads 3";
       },
       "", "", "net::HttpServer runs that many I/O threads"});
  add("/ws/max_clients",
      {1, {{"/ws/max_ingest", 1}},
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         for (const auto* c : {&base, &changed}) {
           Server s(*c);
           test::WsClient first;
           ASSERT_TRUE(first.connect(s.port(), "/v1/frames")) << first.error();
           EXPECT_EQ(test::upgrade_request(s.port(), "/v1/frames").status, c == &base ? 101 : 503);
         }
       },
       "", "", "needs max_ingest <= max_clients; a second subscriber is refused with 503"});
  add("/ws/max_ingest",
      {0, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         EXPECT_EQ(test::upgrade_request(a.port(), "/v1/ingest").status, 101);
         EXPECT_EQ(test::upgrade_request(b.port(), "/v1/ingest").status, 403);
         EXPECT_EQ(test::upgrade_request(b.port(), "/v1/frames").status, 101) << "subscribers are still served";
       },
       "ComputeServerAndOutputKeys", "", "/v1/ingest refused with 403 (and behaved still starts: e2e)"});
  add("/ws/max_message_bytes",
      {1024, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         const std::vector<std::uint8_t> pcm(2000, 0);
         for (const auto* c : {&base, &changed}) {
           Server s(*c);
           test::WsClient w;
           ASSERT_TRUE(start_ingest(w, s.port()));
           ASSERT_TRUE(w.send_binary(pcm.data(), pcm.size()));
           if (c == &base) {
             EXPECT_TRUE(eventually([&] { return s.handler.audio_messages() == 1; })) << "2000 bytes of audio accepted";
           } else {
             EXPECT_EQ(read_json(w).value("code", ""), "message_too_large");
             EXPECT_EQ(s.handler.audio_messages(), 0u);
           }
         }
       },
       "", "", "a 2000-byte audio message is accepted by default, refused (message_too_large) above 1024"});
  add("/ws/max_text_bytes",
      {256, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         for (const auto* c : {&base, &changed}) {
           Server s(*c);
           test::WsClient w;
           ASSERT_TRUE(w.connect(s.port(), "/v1/ingest"));
           ASSERT_TRUE(w.send_text(std::string(299, ' ') + "x"));
           EXPECT_EQ(read_json(w).value("code", ""), c == &base ? "bad_json" : "message_too_large");
         }
       },
       "", "", "a 300-byte text message is read (bad JSON) by default, refused above 256"});
  add("/ws/ping_interval_s",
      {0.1, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         EXPECT_GE(raw_subscriber(b.port(), 5, 2).pings, 2) << "pings every 0.1 s";
         EXPECT_EQ(raw_subscriber(a.port(), 0.6, 1).pings, 0) << "the default pings every 10 s";
       },
       "", "", "a subscriber gets WebSocket pings at that interval"});
  add("/ws/dead_after_s",
      {0.5, {{"/ws/ping_interval_s", 0.1}},
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         const int many = 1 << 30;
         EXPECT_TRUE(raw_subscriber(b.port(), 5, many).closed) << "dropped 0.5 s after its last answer";
         EXPECT_FALSE(raw_subscriber(a.port(), 1.5, many).closed) << "the default waits 30 s";
       },
       "", "", "needs ping_interval_s below it; a peer that never answers is dropped"});
  add("/ws/ingest_idle_s",
      {0.3, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         test::WsClient wa, wb;
         ASSERT_TRUE(start_ingest(wa, a.port()));
         ASSERT_TRUE(start_ingest(wb, b.port()));
         EXPECT_TRUE(eventually([&] { return b.handler.stop_count() == 1; }));
         {
           std::lock_guard<std::mutex> l(b.handler.mu);
           ASSERT_EQ(b.handler.stops.size(), 1u);
           EXPECT_EQ(b.handler.stops[0], "idle");
         }
         EXPECT_EQ(a.handler.stop_count(), 0u) << "the default waits 10 s";
       },
       "", "", "an ingest stream without audio ends (idle)"});
  add("/ws/no_stream_close_s",
      {0.3, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         test::WsClient wa, wb;
         ASSERT_TRUE(wa.connect(a.port(), "/v1/ingest"));
         ASSERT_TRUE(wb.connect(b.port(), "/v1/ingest"));
         EXPECT_TRUE(wb.wait_closed(5));
         EXPECT_EQ(wb.close_code(), 1000);
         EXPECT_FALSE(wa.closed()) << "the default waits 30 s";
       },
       "", "", "an ingest socket that starts no stream is closed"});
  add("/ws/send_queue",
      {1000, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         constexpr int kFrames = 300;
         const std::string pad(32 * 1024, 'x');  // 9.6 MB in all: more than the socket buffers hold
         auto delivered = [&](const DaemonConfig& c) {
           Server s(c);
           test::WsClient slow;
           if (!slow.connect(s.port(), "/v1/frames?stream=mic", {}, 5, 4096)) return -1;
           (void)slow.read(5);  // the inactive hello
           s.server->stream_hello("mic", json{{"type", "hello"}, {"stream", {{"id", "mic"}, {"epoch", 1}, {"active", true}}}}.dump(), false);
           for (int i = 0; i < kFrames; ++i)
             s.server->stream_frame("mic", std::make_shared<const std::string>(
                                               nlohmann::ordered_json{{"type", "frame"}, {"seq", i}, {"pad", pad}}.dump()));
           int frames = 0;
           while (const auto m = slow.read(2)) {
             if (m->find("\"seq\":" + std::to_string(kFrames - 1) + ",") != std::string::npos) {
               ++frames;
               break;
             }
             frames += m->rfind(R"({"type":"frame")", 0) == 0;
           }
           return frames;
         };
         EXPECT_LT(delivered(base), kFrames) << "the default queue of 60 drops the oldest frames of a stalled reader";
         EXPECT_EQ(delivered(changed), kFrames) << "a queue of 1000 keeps them all";
       },
       "", "", "frames queued for a stalled subscriber"});
  add("/ws/ingest_buffer_s",
      {1.0, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         const std::vector<std::uint8_t> pcm(640, 0);
         for (const auto* c : {&base, &changed}) {
           Server s(*c);
           s.handler.buffered = 5;  // the pipeline holds 5 s of this stream's audio
           test::WsClient w;
           ASSERT_TRUE(start_ingest(w, s.port()));
           for (int i = 0; i < 6; ++i) ASSERT_TRUE(w.send_binary(pcm.data(), pcm.size()));
           if (c == &base) {
             EXPECT_TRUE(eventually([&] { return s.handler.audio_messages() == 6; })) << "below the default 10 s: all read";
           } else {
             ASSERT_TRUE(eventually([&] { return s.handler.audio_messages() >= 1; }));
             std::this_thread::sleep_for(300ms);
             EXPECT_EQ(s.handler.audio_messages(), 1u) << "above 1 s: reading pauses";
           }
         }
       },
       "", "", "reading pauses while the stream has more audio buffered"});
  add("/ws/allowed_origins",
      {json::array({"https://app.example"}), json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         const test::Headers origin{{"Origin", "https://app.example"}};
         EXPECT_EQ(test::upgrade_request(a.port(), "/v1/frames", origin).status, 403);
         EXPECT_EQ(test::upgrade_request(b.port(), "/v1/frames", origin).status, 101);
       },
       "", "", "a browser page of that Origin may connect"});
  add("/http/token",
      {"s3cret", json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         EXPECT_EQ(test::http_get(a.port(), "/metrics").status, 200);
         EXPECT_EQ(test::http_get(b.port(), "/metrics").status, 401);
         EXPECT_EQ(test::http_get(b.port(), "/metrics", {{"Authorization", "Bearer s3cret"}}).status, 200);
       },
       "SourceTokenLogAndFollowedStreamKeys", "", "/metrics and /v1/* need the bearer token"});
  const std::string token_file = test::temp_dir("effects_token") + "/token";
  std::ofstream(token_file) << "from-the-file\n";
  add("/http/token_file",
      {token_file, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         Server a(base), b(changed);
         EXPECT_EQ(test::http_get(a.port(), "/metrics").status, 200);
         EXPECT_EQ(test::http_get(b.port(), "/metrics").status, 401);
         EXPECT_EQ(test::http_get(b.port(), "/metrics", {{"Authorization", "Bearer from-the-file"}}).status, 200);
       },
       "ComputeServerAndOutputKeys", "", "the file's token is required"});

  // udp_out.*
  e2e("/udp_out/enabled", true, "ComputeServerAndOutputKeys", "frame datagrams reach udp_out.targets (none by default)");
  {
    auto receiver = std::make_shared<UdpReceiver>();
    add("/udp_out/targets",
        {json::array({receiver->target()}), json::object(),
         [receiver](const DaemonConfig& base, const DaemonConfig& changed) {
           for (const auto* c : {&base, &changed}) {
             IoThread io;
             net::UdpFrameSink sink(io.io, c->udp_out);
             sink.frame("mic", 1, busy_frame());
             const auto got = receiver->receive(c == &base ? 0.3 : 5);
             if (c == &base) {
               EXPECT_FALSE(got) << "the default target is 127.0.0.1:8766";
             } else {
               ASSERT_TRUE(got);
               EXPECT_NE(got->find("\"type\":\"frame\""), std::string::npos) << *got;
             }
             sink.stop();
           }
         },
         "", "", "net::UdpFrameSink sends there"});
  }

  // udp_in.*
  e2e("/udp_in/enabled", true, "ComputeServerAndOutputKeys", "BHVA datagrams start ingest streams (ignored by default)");
  add("/udp_in/bind",
      {"127.0.0.1:" + std::to_string(test::free_port(true)), json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         EXPECT_EQ(base.udp_in.bind, "127.0.0.1:8767") << "the default (not bound here: another process may own it)";
         IoThread io;
         std::atomic<int> starts{0};
         net::UdpIngestCallbacks cb;
         cb.on_start = [&](const std::string&, std::uint64_t, std::uint32_t) { ++starts; };
         cb.on_audio = [](const std::string&, const float*, std::size_t) {};
         cb.on_end = [](const std::string&, const std::string&) {};
         net::UdpIngest in(io.io, changed.udp_in, cb);
         EXPECT_EQ("127.0.0.1:" + std::to_string(in.port()), changed.udp_in.bind);
         const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
         sockaddr_in a{};
         a.sin_family = AF_INET;
         a.sin_port = htons(in.port());
         a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
         const auto dg = packet(7, 0, 0, net::kUdpFlagStart);
         ::sendto(fd, dg.data(), dg.size(), 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
         ::close(fd);
         EXPECT_TRUE(eventually([&] { return starts > 0; })) << "a START datagram to the bound port opened a stream";
         in.stop();
       },
       "", "", "net::UdpIngest listens there"});
  add("/udp_in/jitter_ms",
      {200, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         auto delivered = [](const net::UdpIngestConfig& c) {
           return run_ingest(c, [](net::UdpIngestEngine& e, auto t0) {
                    const auto a = packet(1, 0, 0, net::kUdpFlagStart), b = packet(1, 2, 640);  // packet 1 is lost
                    e.on_datagram(a.data(), a.size(), t0);
                    e.on_datagram(b.data(), b.size(), t0);
                    e.service(t0 + 100ms);
                  })
               .samples;
         };
         EXPECT_EQ(delivered(base.udp_in), 960u) << "after 100 ms the default 40 ms buffer concealed the hole";
         EXPECT_EQ(delivered(changed.udp_in), 320u) << "a 200 ms buffer still waits for the lost packet";
       },
       "", "", "net::UdpIngestEngine waits longer for a hole"});
  add("/udp_in/max_gap_s",
      {2.0, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         auto ends = [](const net::UdpIngestConfig& c) {
           return run_ingest(c, [](net::UdpIngestEngine& e, auto t0) {
                    const auto a = packet(1, 0, 0, net::kUdpFlagStart), b = packet(1, 1, 320 + 24000);  // 1.5 s later
                    e.on_datagram(a.data(), a.size(), t0);
                    e.on_datagram(b.data(), b.size(), t0 + 10ms);
                  })
               .ends;
         };
         EXPECT_EQ(ends(base.udp_in), std::vector<std::string>{"udp-1:gap"});
         EXPECT_TRUE(ends(changed.udp_in).empty()) << "a 1.5 s jump is within 2 s";
       },
       "", "", "net::UdpIngestEngine: a jump in the sample clock ends the stream only beyond it"});
  add("/udp_in/idle_s",
      {5.0, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         auto ends = [](const net::UdpIngestConfig& c) {
           return run_ingest(c, [](net::UdpIngestEngine& e, auto t0) {
                    const auto a = packet(1, 0, 0, net::kUdpFlagStart);
                    e.on_datagram(a.data(), a.size(), t0);
                    e.service(t0 + 3s);
                  })
               .ends;
         };
         EXPECT_EQ(ends(base.udp_in), std::vector<std::string>{"udp-1:idle"});
         EXPECT_TRUE(ends(changed.udp_in).empty()) << "3 s of silence is within 5 s";
       },
       "", "", "net::UdpIngestEngine ends a silent stream later"});
  add("/udp_in/max_streams",
      {1, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         auto second = [](const net::UdpIngestConfig& c) {
           IngestLog log;
           net::UdpIngestEngine e(c, log.callbacks());
           const auto t0 = net::UdpIngestEngine::Clock::now();
           const auto a = packet(1, 0, 0, net::kUdpFlagStart), b = packet(2, 0, 0, net::kUdpFlagStart);
           e.on_datagram(a.data(), a.size(), t0);
           return e.on_datagram(b.data(), b.size(), t0);
         };
         EXPECT_EQ(second(base.udp_in), net::UdpIngestResult::ok);
         EXPECT_EQ(second(changed.udp_in), net::UdpIngestResult::too_many_streams);
       },
       "", "", "net::UdpIngestEngine refuses a second stream"});

  // greta.*
  e2e("/greta/zmq/enabled", false, "ComputeServerAndOutputKeys", "no ZeroMQ PUB (HEADER and DATA by default)");
  add("/greta/zmq/endpoint",
      {"tcp://127.0.0.1:" + std::to_string(test::free_port()), json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         EXPECT_EQ(base.greta_zmq.endpoint, "tcp://127.0.0.1:5000") << "the default (not bound here: another process may own it)";
         net::GretaZmqPublisher pub(changed.greta_zmq);
         EXPECT_EQ(pub.endpoint(), changed.greta_zmq.endpoint);
         const std::uint16_t port = static_cast<std::uint16_t>(std::stoi(changed.greta_zmq.endpoint.substr(16)));
         EXPECT_TRUE(accepts_on("127.0.0.1", port));
         pub.stop();
       },
       "", "", "net::GretaZmqPublisher binds there"});
  add("/greta/zmq/header_interval_s",
      {0.1, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         net::GretaZmqConfig a = base.greta_zmq, b = changed.greta_zmq;
         a.endpoint = b.endpoint = "tcp://127.0.0.1:*";
         net::GretaZmqPublisher pa(a), pb(b);
         EXPECT_TRUE(eventually([&] { return pb.counters().headers >= 6; }));
         EXPECT_LT(pa.counters().headers, pb.counters().headers) << "HEADER every 1 s by default, every 0.1 s here";
       },
       "", "", "net::GretaZmqPublisher repeats HEADER more often (the endpoint is set to an ephemeral port in code)"});
  add("/greta/zmq/au_c",
      {"threshold", json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         const auto f = busy_frame();
         EXPECT_NE(net::greta_data_line(1, f.v, base.greta_zmq), net::greta_data_line(1, f.v, changed.greta_zmq))
             << "AU01_c of AU01_r = 0.5: 1 with ones, 0 with threshold";
       },
       "", "", "net::greta_data_line"});
  add("/greta/zmq/invert_gaze_y",
      {true, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         const auto f = busy_frame();
         const std::string a = net::greta_data_line(1, f.v, base.greta_zmq), b = net::greta_data_line(1, f.v, changed.greta_zmq);
         EXPECT_NE(a, b);
         EXPECT_NE(a.find(",-0.3"), std::string::npos) << a;
         EXPECT_NE(b.find(",0.3"), std::string::npos) << b;
       },
       "", "", "net::greta_data_line negates gaze y"});
  e2e("/greta/asap/enabled", true, "ComputeServerAndOutputKeys", "behaved connects to greta.asap.connect and sends lines (never by default)");
  add("/greta/asap/connect",
      {"127.0.0.1:" + std::to_string(test::free_port()), json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         const auto hp = changed.greta_asap.connect;
         TcpListener l(static_cast<std::uint16_t>(std::stoi(hp.substr(hp.find(':') + 1))));
         ASSERT_TRUE(l.ok());
         {
           net::GretaAsapClient c(base.greta_asap);
           EXPECT_FALSE(l.accept_within(0.5)) << "the default is 127.0.0.1:4000";
         }
         net::GretaAsapClient c(changed.greta_asap);
         EXPECT_TRUE(l.accept_within(5));
         EXPECT_TRUE(eventually([&] { return c.counters().connected; }));
       },
       "", "", "net::GretaAsapClient connects there"});
  add("/greta/asap/retry_s",
      {0.2, json::object(),
       [](const DaemonConfig& base, const DaemonConfig& changed) {
         const std::uint16_t port = test::free_port();
         auto client = [&](const DaemonConfig& c, std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink) {
           net::GretaAsapConfig o = c.greta_asap;
           o.connect = "127.0.0.1:" + std::to_string(port);
           return std::make_unique<net::GretaAsapClient>(o, std::make_shared<spdlog::logger>("asap", sink));
         };
         auto sa = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16), sb = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16);
         auto refused = [](const std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt>& s) {
           for (const auto& l : s->last_formatted())
             if (l.find("cannot connect") != std::string::npos) return true;
           return false;
         };
         const auto a = client(base, sa), b = client(changed, sb);
         ASSERT_TRUE(eventually([&] { return refused(sa) && refused(sb); })) << "both tried once while nothing listened";
         TcpListener l(port);
         ASSERT_TRUE(l.ok());
         EXPECT_TRUE(eventually([&] { return b->counters().connected; })) << "retried after 0.2 s";
         EXPECT_FALSE(a->counters().connected) << "the default retries after 2 s";
       },
       "", "", "net::GretaAsapClient retries a refused connection sooner (connect set to a test port in code)"});

  // vmc.*
  e2e("/vmc/enabled", true, "ComputeServerAndOutputKeys", "OSC datagrams reach vmc.target (none by default)");
  {
    auto receiver = std::make_shared<UdpReceiver>();
    add("/vmc/target",
        {receiver->target(), json::object(),
         [receiver](const DaemonConfig& base, const DaemonConfig& changed) {
           for (const auto* c : {&base, &changed}) {
             net::VmcSink sink(c->vmc);
             sink.push(busy_frame());
             const auto got = receiver->receive(c == &base ? 0.3 : 5);
             if (c == &base) EXPECT_FALSE(got) << "the default target is 127.0.0.1:39539";
             else EXPECT_TRUE(got && got->rfind("#bundle", 0) == 0);
             sink.stop();
           }
         },
         "", "", "net::VmcSink sends there"});
  }
  auto vmc_messages_differ = [](const std::string& what) -> Check {
    return [what](const DaemonConfig& base, const DaemonConfig& changed) {
      const auto f = busy_frame();
      const auto a = net::vmc_messages(f.v, 0.0, base.vmc), b = net::vmc_messages(f.v, 0.0, changed.vmc);
      EXPECT_TRUE(a != b) << what << ": net::vmc_messages gave the same messages";
      bool found = false;
      for (const auto& m : b)
        for (const auto& arg : m.args)
          if (const auto* s = std::get_if<std::string>(&arg); s && *s == what) found = true;
      EXPECT_TRUE(found) << "no message names " << what;
    };
  };
  auto vmc_datagrams_differ = [](const DaemonConfig& base, const DaemonConfig& changed) {
    const auto f = busy_frame();
    const auto m = net::vmc_messages(f.v, 0.0, base.vmc);
    const auto a = net::vmc_datagrams(m, base.vmc), b = net::vmc_datagrams(m, changed.vmc);
    EXPECT_GT(b.size(), a.size()) << "datagrams per frame: " << a.size() << " by default, " << b.size() << " here";
  };
  add("/vmc/bundle", {false, json::object(), vmc_datagrams_differ, "", "", "net::vmc_datagrams: one bare message per datagram"});
  add("/vmc/max_datagram", {256, json::object(), vmc_datagrams_differ, "", "", "net::vmc_datagrams: bundles split smaller"});
  add("/vmc/eyes", {"blendshapes", json::object(), vmc_messages_differ("eyeLookUpLeft"), "", "", "net::vmc_messages: eyeLook* shapes"});
  add("/vmc/blendshape_set", {"vrm0", json::object(), vmc_messages_differ("Joy"), "", "", "net::vmc_messages: the VRM 0.x presets"});
  add("/vmc/au_map",
      {{{"AU12", json::array({{{"shape", "behaveTestShape"}, {"gain", 2}}})}}, json::object(), vmc_messages_differ("behaveTestShape"),
       "", "", "net::vmc_messages: AU12 drives the shape named"});
  for (const char* bone : {"Head", "LeftEye", "RightEye"})
    add(std::string("/vmc/bone_pos/") + bone,
        {json::array({0.5, 1.5, -0.25}), json::object(),
         [bone = std::string(bone)](const DaemonConfig& base, const DaemonConfig& changed) {
           auto position = [&](const DaemonConfig& c) {
             for (const auto& m : net::vmc_messages(busy_frame().v, 0.0, c.vmc))
               if (m.address == "/VMC/Ext/Bone/Pos" && std::get<std::string>(m.args.at(0)) == bone)
                 return std::vector<float>{std::get<float>(m.args.at(1)), std::get<float>(m.args.at(2)), std::get<float>(m.args.at(3))};
             return std::vector<float>{};
           };
           EXPECT_EQ(position(changed), (std::vector<float>{0.5f, 1.5f, -0.25f}));
           EXPECT_NE(position(base), position(changed));
         },
         "", "", "net::vmc_messages: the bone's position"});

  // csv_out.*, outputs.*, log.*
  const std::string csv_dir = test::temp_dir("effects_csv") + "/rec";
  e2e("/csv_out/dir", csv_dir, "ComputeServerAndOutputKeys", "the recordings are written there");
  e2e("/csv_out/greta25", true, "ComputeServerAndOutputKeys", "needs dir; <stream>-<epoch>.greta25.csv appears (not with the default)",
      {{"/csv_out/dir", csv_dir}});
  e2e("/csv_out/openface", true, "ComputeServerAndOutputKeys", "needs dir; <stream>-<epoch>.openface.csv appears (not with the default)",
      {{"/csv_out/dir", csv_dir}});
  e2e("/outputs/source", "udp-7", "ComputeServerAndOutputKeys",
      "the push outputs follow that stream; auto follows the most recently started ingest stream");
  e2e("/shutdown/drain_s", 1.5, "ShutdownDrainKey",
      "SIGTERM with an open ingest stream: it gets drain_s to finish before it ends with reason shutdown");
  // conversation.*
  e2e("/conversation/enabled", false, "ConversationKeys", "frames carry no mode and no style; the hello no role");
  e2e("/conversation/partner", "user", "ConversationKeys", "an agent stream whose start names no partner listens to this one");
  e2e("/conversation/partner_streams", json::array({"user"}), "ConversationKeys",
      "a stream of that id is a partner: hello role partner, no frames published");
  for (const auto& f : core::style_fields())
    e2e(std::string("/conversation/style/") + f.name, f.name == std::string("head") ? 0.5 : f.name == std::string("gaze") ? 1.5 : f.lo < 0 ? 0.5 : 0.25,
        "ConversationKeys", "the agent's hello and first frame carry it in their style");
  e2e("/log/level", "warn", "ComputeServerAndOutputKeys", "no info lines on standard error");
  e2e("/log/target", "journal", "SourceTokenLogAndFollowedStreamKeys",
      "the log leaves standard error (whether the journal gets it needs journald, which this machine does not run)");
  return r;
}

const std::map<std::string, Entry>& registry() {
  static const std::map<std::string, Entry> r = build_registry();
  return r;
}

std::vector<std::string> unit_keys() {
  std::vector<std::string> k;
  for (const auto& [p, e] : registry())
    if (e.check) k.push_back(p);
  return k;
}

}  // namespace

// ---- The guard: every key has an entry, every entry is a key ---------------------------------------

TEST(ConfigEffects, EveryKeyOfTheSchemaHasAnEffectEntry) {
  std::vector<std::string> keys;
  for (const auto& f : config::daemon_schema().fields()) keys.push_back(pointer_of(f.path));
  for (const auto& k : keys) EXPECT_EQ(registry().count(k), 1u) << k << ": a configuration key without an effect test";
  for (const auto& [p, e] : registry())
    EXPECT_NE(std::find(keys.begin(), keys.end(), p), keys.end()) << p << ": in the registry but not a key of daemon_schema()";
  EXPECT_EQ(registry().size(), keys.size());
}

TEST(ConfigEffects, EveryEntryIsCheckedSomewhere) {
  const std::string e2e = read_text(kE2eFile);
  ASSERT_FALSE(e2e.empty()) << kE2eFile;
  for (const auto& [p, e] : registry()) {
    EXPECT_TRUE(e.check || !e.e2e.empty()) << p << ": neither a unit check nor an e2e test";
    EXPECT_FALSE(e.note.empty()) << p << ": say what the check shows";
    if (!e.e2e.empty()) {
      EXPECT_NE(e2e.find("TEST(ConfigEffectsE2E, " + e.e2e + ")"), std::string::npos) << p << ": no e2e test " << e.e2e;
      EXPECT_NE(e2e.find("\"" + p + "\""), std::string::npos) << p << ": " << kE2eFile << " does not check it";
    }
  }
}

// The values are valid and not the defaults, so that each check compares two behaviours.
TEST(ConfigEffects, EveryValueParsesAndDiffersFromTheDefault) {
  const json defaults = config::to_json(DaemonConfig{});
  for (const auto& [p, e] : registry()) {
    const json doc = with(document(e.needs), p, e.value);
    DaemonConfig c;
    ASSERT_NO_THROW(c = config::parse_config(doc, kSrc)) << p << " = " << e.value.dump();
    EXPECT_NE(config::to_json(c)[json::json_pointer(p)], defaults[json::json_pointer(p)]) << p << ": " << e.value.dump() << " is the default";
  }
}

// ---- One test per key with a unit check --------------------------------------------------------------

class KeyEffect : public testing::TestWithParam<std::string> {};

TEST_P(KeyEffect, ChangesWhatItsConsumerDoes) {
  const Entry& e = registry().at(GetParam());
  SCOPED_TRACE(GetParam() + " = " + e.value.dump() + (e.needs.empty() ? "" : " with " + e.needs.dump()) + ": " + e.note +
               (e.unobservable.empty() ? "" : " [not observable here: " + e.unobservable + "]"));
  const DaemonConfig base = config::parse_config(document(e.needs), kSrc);
  const DaemonConfig changed = config::parse_config(with(document(e.needs), GetParam(), e.value), kSrc);
  ASSERT_FALSE(config::to_json(base) == config::to_json(changed));
  e.check(base, changed);
}

INSTANTIATE_TEST_SUITE_P(Keys, KeyEffect, testing::ValuesIn(unit_keys()), [](const testing::TestParamInfo<std::string>& i) {
  std::string n;
  for (char c : i.param.substr(1)) n += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
  return n;
});

// The shipped bundle was trained without dropout: its dropout mode would be its eval mode, a key
// without effect; ModelSource refuses it, as it refuses noise for a bundle that is not a CGAN.
TEST(ConfigEffects, DropoutModeNeedsABundleWithDropout) {
  const core::Model shipped = core::Model::load(std::string(BEHAVE_SOURCE_DIR) + "/models/default");
  ASSERT_EQ(shipped.manifest().architecture.dropout, 0.0);
  const DaemonConfig c = config::parse_config(with(json::object(), "/inference/stochastic", "dropout"), kSrc);
  try {
    core::ModelSource src(shipped, c.windows, c.inference);
    ADD_FAILURE() << "dropout mode accepted for a bundle without dropout";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("dropout"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(core::ModelSource(dropout_model(), c.windows, c.inference));
}
