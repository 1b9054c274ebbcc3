// The HTTP + WebSocket server (protocols.md §2) over real loopback sockets, port 0, with a fake
// daemon (FakeHandler). Every read has a timeout, so a bug fails a test instead of hanging it.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <thread>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "behave/net/http_server.hpp"
#include "http_util.hpp"
#include "ws_client.hpp"

using namespace behave::net;
using behave::test::HttpResult;
using behave::test::WsClient;
using json = nlohmann::json;
using namespace std::chrono_literals;

namespace {

std::string hello(const std::string& id, int epoch, bool active = true, const std::string& source = "ws") {
  return json{{"type", "hello"}, {"v", 1}, {"stream", {{"id", id}, {"epoch", epoch}, {"active", active}, {"source", source}}}}
      .dump();
}
std::string frame(int seq, std::size_t pad = 0) {  // "pad" last: seq_of() reads the head only
  return nlohmann::ordered_json{{"type", "frame"}, {"seq", seq}, {"pad", std::string(pad, 'x')}}.dump();
}
// The seq of a frame() message without parsing its (possibly 32 KB) padding; -1 if none.
int seq_of(const std::optional<std::string>& m) {
  if (!m || m->rfind(R"({"type":"frame","seq":)", 0) != 0) return -1;
  return std::atoi(m->c_str() + 22);
}
std::string end_msg(const std::string& id, int epoch, const std::string& reason = "stop") {
  return json{{"type", "end"}, {"stream", id}, {"epoch", epoch}, {"reason", reason}}.dump();
}

struct FakeHandler : ServerHandler {
  HttpServer* server = nullptr;
  std::mutex mu;
  std::condition_variable cv;
  std::vector<std::pair<std::uint64_t, IngestStart>> starts;
  std::vector<std::pair<std::uint64_t, std::string>> stops;
  std::vector<std::vector<float>> audio;
  std::atomic<double> buffered{0};
  std::string start_reply;  // non-empty: refuse with this code
  int epoch = 0;

  std::string healthz(int& status) override {
    status = 200;
    return R"({"status":"ok","uptime_s":1.0,"model":"test","streams":0})";
  }
  std::string metrics_text() override {
    return "# HELP behave_frames_total Frames.\n# TYPE behave_frames_total counter\nbehave_frames_total{source=\"mic\"} 5\n"
           "# HELP behave_frames_dropped_total Dropped.\n# TYPE behave_frames_dropped_total counter\n"
           "behave_frames_dropped_total{output=\"udp\"} 1\n";
  }
  std::string inactive_hello(const std::string& id) override { return hello(id, 0, false, "none"); }
  std::string ingest_start(std::uint64_t session, const IngestStart& s, std::string& message) override {
    std::string hello_text;
    {
      std::lock_guard<std::mutex> lk(mu);
      starts.emplace_back(session, s);
      if (!start_reply.empty()) {
        message = "refused by the test";
        cv.notify_all();
        return start_reply;
      }
      hello_text = hello(s.stream_id, ++epoch);
      cv.notify_all();
    }
    server->stream_hello(s.stream_id, hello_text, true);  // the ack, published from inside the call
    return "";
  }
  double ingest_audio(std::uint64_t, const float* mono, std::size_t n) override {
    std::lock_guard<std::mutex> lk(mu);
    audio.emplace_back(mono, mono + n);
    cv.notify_all();
    return buffered.load();
  }
  double buffered_seconds(std::uint64_t) override { return buffered.load(); }
  void ingest_stop(std::uint64_t session, const std::string& reason) override {
    std::lock_guard<std::mutex> lk(mu);
    stops.emplace_back(session, reason);
    cv.notify_all();
  }

  bool wait(const std::function<bool()>& pred, double timeout_s = 5) {
    std::unique_lock<std::mutex> lk(mu);
    return cv.wait_for(lk, std::chrono::duration<double>(timeout_s), pred);
  }
  std::size_t audio_count() {
    std::lock_guard<std::mutex> lk(mu);
    return audio.size();
  }
  std::vector<std::string> stop_reasons() {
    std::lock_guard<std::mutex> lk(mu);
    std::vector<std::string> r;
    for (const auto& s : stops) r.push_back(s.second);
    return r;
  }
};

HttpServerOptions test_options() {
  HttpServerOptions o;
  o.port = 0;
  o.shutdown_grace_s = 1;
  return o;
}

struct Fixture {
  FakeHandler handler;
  std::unique_ptr<HttpServer> server;
  explicit Fixture(HttpServerOptions o = test_options()) {
    server = std::make_unique<HttpServer>(std::move(o), handler);
    handler.server = server.get();
    server->start();
  }
  std::uint16_t port() const { return server->port(); }
};

json parse(const std::optional<std::string>& m) {
  if (!m) return json();
  return json::parse(*m, nullptr, false);
}

json expect_error(WsClient& c, const std::string& code, bool fatal = false) {
  const json j = parse(c.read());
  EXPECT_EQ(j.value("type", ""), "error") << j.dump();
  EXPECT_EQ(j.value("code", ""), code) << j.dump();
  EXPECT_EQ(j.value("fatal", !fatal), fatal) << j.dump();
  return j;
}

std::vector<std::uint8_t> s16(std::initializer_list<int> q) {
  std::vector<std::uint8_t> b;
  for (int v : q) {
    const auto u = static_cast<std::uint16_t>(static_cast<std::int16_t>(v));
    b.push_back(static_cast<std::uint8_t>(u & 0xff));
    b.push_back(static_cast<std::uint8_t>(u >> 8));
  }
  return b;
}
std::vector<std::uint8_t> f32(std::initializer_list<float> f) {
  std::vector<std::uint8_t> b(f.size() * 4);
  std::size_t i = 0;
  for (float v : f) {
    std::uint32_t u;
    std::memcpy(&u, &v, 4);
    for (int k = 0; k < 4; ++k) b[i++] = static_cast<std::uint8_t>(u >> (8 * k));
  }
  return b;
}

std::uint64_t metric(std::uint16_t port, const std::string& line_prefix) {
  const auto r = behave::test::http_get(port, "/metrics");
  const auto p = r.body.find("\n" + line_prefix + " ");
  if (p == std::string::npos) return ~0ull;
  return std::stoull(r.body.substr(p + line_prefix.size() + 2));
}

bool eventually(const std::function<bool()>& pred, double timeout_s = 5) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!pred()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(10ms);
  }
  return true;
}

}  // namespace

// ---------------------------------------------------------------- pure helpers

TEST(HttpServerUtil, TargetsAndPercentDecoding) {
  detail::Target t;
  ASSERT_TRUE(detail::parse_target("/v1/frames?stream=tts&token=a%2Bb+c", t));
  EXPECT_EQ(t.path, "/v1/frames");
  ASSERT_NE(t.param("stream"), nullptr);
  EXPECT_EQ(*t.param("stream"), "tts");
  EXPECT_EQ(*t.param("token"), "a+b+c");
  ASSERT_TRUE(detail::parse_target("/%2e%2e/x", t));
  EXPECT_EQ(t.path, "/../x");
  EXPECT_FALSE(detail::parse_target("/a%2", t));
  EXPECT_FALSE(detail::parse_target("/a%zz", t));
  EXPECT_FALSE(detail::parse_target("/a%00b", t));
  EXPECT_FALSE(detail::parse_target("http://host/x", t));
  std::string rel;
  EXPECT_TRUE(detail::static_relative_path("/", rel));
  EXPECT_EQ(rel, "index.html");
  EXPECT_TRUE(detail::static_relative_path("/js/app.js", rel));
  EXPECT_EQ(rel, "js/app.js");
  EXPECT_FALSE(detail::static_relative_path("/../etc/passwd", rel));
  EXPECT_FALSE(detail::static_relative_path("/a/../../b", rel));
  EXPECT_FALSE(detail::static_relative_path("/.git/config", rel));
  EXPECT_FALSE(detail::static_relative_path("/a//b", rel));
  EXPECT_FALSE(detail::static_relative_path("/a\\..\\b", rel));
  EXPECT_EQ(detail::content_type_for("a/b.JS"), "text/javascript; charset=utf-8");
  EXPECT_EQ(detail::content_type_for("x.wav"), "audio/wav");
  EXPECT_EQ(detail::content_type_for("x"), "application/octet-stream");
}

TEST(HttpServerUtil, OriginsTokensIds) {
  const std::vector<std::string> allowed = {"https://app.example"};
  EXPECT_TRUE(detail::origin_allowed("http://localhost", {}));
  EXPECT_TRUE(detail::origin_allowed("http://localhost:3000", {}));
  EXPECT_TRUE(detail::origin_allowed("https://127.0.0.1:8765", {}));
  EXPECT_TRUE(detail::origin_allowed("http://[::1]:80", {}));
  EXPECT_TRUE(detail::origin_allowed("https://APP.example/", allowed));
  EXPECT_FALSE(detail::origin_allowed("http://localhost.evil.com", {}));
  EXPECT_FALSE(detail::origin_allowed("http://127.0.0.1.evil.com:80", {}));
  EXPECT_FALSE(detail::origin_allowed("http://localhost:80@evil.com", {}));
  EXPECT_FALSE(detail::origin_allowed("null", {}));
  EXPECT_FALSE(detail::origin_allowed("https://app.example.evil", allowed));
  EXPECT_EQ(detail::bearer_token("Bearer abc").value_or(""), "abc");
  EXPECT_EQ(detail::bearer_token("bearer  abc ").value_or(""), "abc");
  EXPECT_FALSE(detail::bearer_token("Basic abc"));
  EXPECT_TRUE(detail::token_equal("s3cret", "s3cret"));
  EXPECT_FALSE(detail::token_equal("s3cre", "s3cret"));
  EXPECT_FALSE(detail::token_equal("", ""));
  EXPECT_TRUE(detail::valid_stream_id("tts_1.a-b"));
  EXPECT_FALSE(detail::valid_stream_id(""));
  EXPECT_FALSE(detail::valid_stream_id(std::string(33, 'a')));
  EXPECT_FALSE(detail::valid_stream_id("a b"));
  for (const char* taken : {"auto", "mic", "udp-1", "udp-60", "ws-0", "ws-12"})
    EXPECT_NE(detail::reserved_stream_id(taken), "") << taken;
  for (const char* free_id : {"tts", "udp-", "udp-x", "udp-6a", "ws-", "ws-abc", "mic2", "my-udp-1", "Mic"})
    EXPECT_EQ(detail::reserved_stream_id(free_id), "") << free_id;
}

TEST(HttpServerUtil, MetricsMergeKeepsOneGroupPerFamily) {
  const std::string base = "# TYPE a counter\na 1\n# TYPE b counter\nb{output=\"udp\"} 2\n# TYPE c gauge\nc 3\n";
  const auto m = detail::merge_metrics(base, {{"b", "counter", "B.", {"b{output=\"ws\"} 7"}},
                                              {"d", "gauge", "D.", {"d 4"}}});
  EXPECT_EQ(m, "# TYPE a counter\na 1\n# TYPE b counter\nb{output=\"udp\"} 2\nb{output=\"ws\"} 7\n# TYPE c gauge\nc 3\n"
               "# HELP d D.\n# TYPE d gauge\nd 4\n");
}

TEST(HttpServerUtil, OptionsValidateNamesTheKey) {
  HttpServerOptions o;
  EXPECT_EQ(o.validate(), "");
  o.max_clients = 0;
  EXPECT_NE(o.validate().find("ws.max_clients = 0"), std::string::npos) << o.validate();
  o = HttpServerOptions{};
  o.dead_after_s = 5;
  EXPECT_NE(o.validate().find("ws.dead_after_s"), std::string::npos);
  FakeHandler h;
  o.send_queue = 0;
  EXPECT_THROW(std::make_unique<HttpServer>(o, h), std::invalid_argument);
}

TEST(HttpServerUtil, PcmDecoding) {
  std::vector<float> mono;
  auto b = s16({32767, -32767, 16384, 0});
  auto r = detail::decode_pcm(b.data(), b.size(), PcmFormat::s16le, 2, mono);
  ASSERT_EQ(r.code, "");
  ASSERT_EQ(mono.size(), 2u);
  EXPECT_FLOAT_EQ(mono[0], 0.0f);
  EXPECT_FLOAT_EQ(mono[1], 16384.0f / 32767.0f / 2.0f);
  r = detail::decode_pcm(b.data(), 3, PcmFormat::s16le, 1, mono);
  EXPECT_EQ(r.code, "bad_length");
  EXPECT_EQ(r.message, "3 bytes, not a multiple of 2");
  r = detail::decode_pcm(b.data(), 0, PcmFormat::s16le, 1, mono);
  EXPECT_EQ(r.code, "bad_length");
  auto f = f32({0.5f, 2.0f, -3.0f, std::numeric_limits<float>::infinity()});
  r = detail::decode_pcm(f.data(), 12, PcmFormat::f32le, 1, mono);
  EXPECT_EQ(r.code, "");
  EXPECT_EQ(r.clipped, 2u);
  EXPECT_EQ(mono, (std::vector<float>{0.5f, 1.0f, -1.0f}));
  r = detail::decode_pcm(f.data(), 16, PcmFormat::f32le, 1, mono);
  EXPECT_EQ(r.code, "nonfinite_samples");
}

TEST(HttpServerUtil, BindFailureNamesAddressAndError) {
  Fixture a;
  auto o = test_options();
  o.port = a.port();
  FakeHandler h;
  HttpServer b(o, h);
  try {
    b.start();
    FAIL() << "second bind succeeded";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("127.0.0.1:" + std::to_string(a.port())), std::string::npos) << m;
    EXPECT_NE(m.find("in use"), std::string::npos) << m;
  }
  // An address that is not an IP literal is refused when the server is made, before any bind.
  auto bad = test_options();
  bad.bind = "not-an-ip";
  try {
    HttpServer c(bad, h);
    FAIL() << "accepted http.bind = not-an-ip";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("http.bind = \"not-an-ip\""), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- HTTP

TEST(HttpServerHttp, HealthzMetricsNotFoundMethodNotAllowed) {
  Fixture f;
  auto r = behave::test::http_get(f.port(), "/healthz");
  EXPECT_EQ(r.status, 200) << r.error;
  EXPECT_EQ(r.header("content-type"), "application/json");
  EXPECT_EQ(json::parse(r.body).value("status", ""), "ok");

  r = behave::test::http_get(f.port(), "/metrics");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.header("content-type"), "text/plain; version=0.0.4; charset=utf-8");
  EXPECT_NE(r.body.find("behave_frames_total{source=\"mic\"} 5\n"), std::string::npos);
  EXPECT_NE(r.body.find("behave_frames_dropped_total{output=\"udp\"} 1\nbehave_frames_dropped_total{output=\"ws\"} 0\n"),
            std::string::npos)
      << r.body;
  EXPECT_EQ(r.body.find("# TYPE behave_frames_dropped_total"), r.body.rfind("# TYPE behave_frames_dropped_total"));
  for (const char* fam : {"behave_ws_clients 0", "behave_ingest_errors_total{code=\"bad_length\"} 0",
                          "behave_ws_messages_too_large_total 0", "behave_ws_refused_total{reason=\"too_many_clients\"} 0"})
    EXPECT_NE(r.body.find(fam), std::string::npos) << fam;

  r = behave::test::http_get(f.port(), "/nope");
  EXPECT_EQ(r.status, 404);
  EXPECT_EQ(r.body, R"({"type":"error","code":"not_found"})");
  r = behave::test::http_get(f.port(), "/");  // no web_root
  EXPECT_EQ(r.status, 404);
  r = behave::test::http_request(f.port(), "POST", "/healthz");
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(json::parse(r.body).value("code", ""), "method_not_allowed");
  EXPECT_EQ(r.header("allow"), "GET");
  r = behave::test::http_request(f.port(), "DELETE", "/v1/frames");
  EXPECT_EQ(r.status, 405);
  r = behave::test::http_get(f.port(), "/v1/frames");  // not an upgrade
  EXPECT_EQ(r.status, 426);
}

TEST(HttpServerHttp, TokenViaHeaderOrQuery) {
  auto o = test_options();
  o.token = "s3cret";
  Fixture f(o);
  auto r = behave::test::http_get(f.port(), "/metrics");
  EXPECT_EQ(r.status, 401);
  EXPECT_EQ(r.header("www-authenticate"), "Bearer");
  EXPECT_EQ(json::parse(r.body).value("code", ""), "unauthorized");
  EXPECT_EQ(behave::test::http_get(f.port(), "/metrics", {{"Authorization", "Bearer wrong"}}).status, 401);
  EXPECT_EQ(behave::test::http_get(f.port(), "/metrics", {{"Authorization", "Bearer s3cret"}}).status, 200);
  EXPECT_EQ(behave::test::http_get(f.port(), "/metrics?token=s3cret").status, 200);
  EXPECT_EQ(behave::test::http_get(f.port(), "/metrics?token=s3cre").status, 401);
  EXPECT_EQ(behave::test::http_get(f.port(), "/healthz").status, 200);  // no token needed

  r = behave::test::upgrade_request(f.port(), "/v1/frames");
  EXPECT_EQ(r.status, 401);
  EXPECT_EQ(r.header("www-authenticate"), "Bearer");
  EXPECT_EQ(behave::test::upgrade_request(f.port(), "/v1/ingest?token=nope").status, 401);
  WsClient a, b;
  EXPECT_TRUE(a.connect(f.port(), "/v1/frames?token=s3cret")) << a.error();
  EXPECT_TRUE(b.connect(f.port(), "/v1/ingest", {{"Authorization", "Bearer s3cret"}})) << b.error();
  EXPECT_EQ(parse(a.read()).value("type", ""), "hello");
  const auto m = behave::test::http_get(f.port(), "/metrics?token=s3cret").body;
  EXPECT_NE(m.find("behave_ws_refused_total{reason=\"unauthorized\"} 2\n"), std::string::npos) << m;
}

// GET /v1/audio serves the file source's audio, the user's speech: with http.token set it takes
// the token like /metrics and the WebSockets (it used to be served to anyone). The viewer's own
// files stay public, as a browser loads them before it can send a token.
TEST(HttpServerHttp, SourceAudioTakesTheTokenAndViewerFilesDoNot) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("behave_http_audio_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "web");
  std::ofstream(dir / "web" / "index.html") << "<html>viewer</html>";
  std::ofstream(dir / "speech.wav", std::ios::binary) << std::string("RIFF\0\0\0\0WAVE", 12);
  auto o = test_options();
  o.token = "s3cret";
  o.web_root = (dir / "web").string();
  o.audio_file = (dir / "speech.wav").string();
  {
    Fixture f(o);
    auto r = behave::test::http_get(f.port(), "/v1/audio");
    EXPECT_EQ(r.status, 401);
    EXPECT_EQ(r.header("www-authenticate"), "Bearer");
    EXPECT_EQ(r.body.find("WAVE"), std::string::npos);
    EXPECT_EQ(behave::test::http_get(f.port(), "/v1/audio?token=nope").status, 401);
    r = behave::test::http_get(f.port(), "/v1/audio", {{"Authorization", "Bearer s3cret"}});
    EXPECT_EQ(r.status, 200);
    EXPECT_EQ(r.body.size(), 12u);
    EXPECT_EQ(behave::test::http_get(f.port(), "/v1/audio?token=s3cret").status, 200);
    EXPECT_EQ(behave::test::http_get(f.port(), "/").status, 200);  // the viewer without a token
  }
  o.token.clear();
  {
    Fixture f(o);
    EXPECT_EQ(behave::test::http_get(f.port(), "/v1/audio").status, 200);  // no token configured
  }
  fs::remove_all(dir);
}

// A request that is not HTTP/1.x gets 400 and a close (it used to be closed without a reply).
TEST(HttpServerHttp, MalformedRequestsGet400ThenClose) {
  Fixture f;
  for (const char* bad : {"GET\r\n\r\n", "GET /healthz HTTP/9.9\r\n\r\n", "G@T /healthz HTTP/1.1\r\n\r\n",
                          "GET /healthz HTTP/1.1\r\nno colon here\r\n\r\n", "GET healthz HTTP/1.1\r\n\r\n",
                          "\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03\r\n\r\n"}) {
    const auto r = behave::test::raw_exchange(f.port(), bad, 3);
    EXPECT_TRUE(r.closed) << bad;
    EXPECT_EQ(r.received.rfind("HTTP/1.1 400 ", 0), 0u) << bad << " → " << r.received;
    EXPECT_NE(r.received.find("\"bad_request\""), std::string::npos) << bad << " → " << r.received;
  }
  // A well-formed request on the same server still works.
  EXPECT_EQ(behave::test::http_get(f.port(), "/healthz").status, 200);
}

TEST(HttpServerHttp, OriginRules) {
  auto o = test_options();
  o.allowed_origins = {"https://app.example"};
  Fixture f(o);
  auto r = behave::test::upgrade_request(f.port(), "/v1/ingest", {{"Origin", "http://evil.example"}});
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(json::parse(r.body).value("code", ""), "forbidden_origin");
  EXPECT_EQ(behave::test::upgrade_request(f.port(), "/v1/frames", {{"Origin", "http://localhost.evil.com"}}).status, 403);
  for (const char* ok : {"http://localhost:3000", "http://127.0.0.1", "http://[::1]:8080", "https://app.example"}) {
    WsClient c;
    EXPECT_TRUE(c.connect(f.port(), "/v1/frames", {{"Origin", ok}})) << ok << ": " << c.error();
  }
  WsClient none;
  EXPECT_TRUE(none.connect(f.port(), "/v1/frames")) << none.error();
}

TEST(HttpServerHttp, StaticFilesWithTypesAndNoTraversal) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("behave_http_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "web" / "js");
  const auto write = [](const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; };
  write(dir / "web" / "index.html", "<html>viewer</html>");
  write(dir / "web" / "js" / "app.js", "console.log(1)");
  write(dir / "web" / "style.css", "body{}");
  write(dir / "web" / "logo.png", std::string("\x89PNG\r\n\x1a\n", 8));
  write(dir / "web" / ".hidden", "no");
  write(dir / "secret.txt", "top secret");
  fs::create_symlink(dir / "secret.txt", dir / "web" / "link.txt");
  auto o = test_options();
  o.web_root = (dir / "web").string();
  {
    Fixture f(o);
    auto r = behave::test::http_get(f.port(), "/");
    EXPECT_EQ(r.status, 200);
    EXPECT_EQ(r.body, "<html>viewer</html>");
    EXPECT_EQ(r.header("content-type"), "text/html; charset=utf-8");
    r = behave::test::http_get(f.port(), "/js/app.js");
    EXPECT_EQ(r.status, 200);
    EXPECT_EQ(r.header("content-type"), "text/javascript; charset=utf-8");
    EXPECT_EQ(behave::test::http_get(f.port(), "/style.css").header("content-type"), "text/css; charset=utf-8");
    r = behave::test::http_get(f.port(), "/logo.png");
    EXPECT_EQ(r.header("content-type"), "image/png");
    EXPECT_EQ(r.body.size(), 8u);
    EXPECT_EQ(behave::test::http_get(f.port(), "/index%2Ehtml").status, 200);
    for (const char* bad : {"/../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2Fsecret.txt", "/js/../../secret.txt",
                            "/js/%2e%2e/%2e%2e/secret.txt", "/.hidden", "/link.txt", "/missing.js", "/js/",
                            "/..%5csecret.txt"}) {
      r = behave::test::http_get(f.port(), bad);
      EXPECT_EQ(r.status, 404) << bad;
      EXPECT_EQ(r.body.find("secret"), std::string::npos) << bad;
    }
    EXPECT_EQ(behave::test::http_get(f.port(), "/a%zz").status, 400);
    EXPECT_EQ(behave::test::http_request(f.port(), "POST", "/index.html").status, 405);
  }
  auto missing = test_options();
  missing.web_root = (dir / "nope").string();
  FakeHandler h;
  HttpServer s(missing, h);
  EXPECT_THROW(s.start(), std::runtime_error);
  fs::remove_all(dir);
}

TEST(HttpServerHttp, HandshakeTimeoutClosesSilentConnections) {
  auto o = test_options();
  o.handshake_timeout_s = 0.3;
  Fixture f(o);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(behave::test::silent_connection_closed_within(f.port(), 3));
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
}

// ---------------------------------------------------------------- WebSocket subscribers

TEST(HttpServerWs, MaxClientsRefusedBeforeUpgrade) {
  auto o = test_options();
  o.max_clients = 2;
  o.max_ingest = 1;
  Fixture f(o);
  WsClient a, b;
  ASSERT_TRUE(a.connect(f.port(), "/v1/frames"));
  ASSERT_TRUE(b.connect(f.port(), "/v1/ingest"));
  auto r = behave::test::upgrade_request(f.port(), "/v1/frames");
  EXPECT_EQ(r.status, 503);
  EXPECT_EQ(r.header("retry-after"), "5");
  EXPECT_EQ(json::parse(r.body).value("code", ""), "too_many_clients");
  EXPECT_EQ(metric(f.port(), "behave_ws_clients"), 2u);
  a.close();
  ASSERT_TRUE(eventually([&] { return metric(f.port(), "behave_ws_clients") == 1; }));
  // One slot is free, but the only ingest slot is taken.
  EXPECT_EQ(behave::test::upgrade_request(f.port(), "/v1/ingest").status, 503);
  WsClient c;
  EXPECT_TRUE(c.connect(f.port(), "/v1/frames")) << c.error();
  EXPECT_EQ(metric(f.port(), "behave_ws_refused_total{reason=\"too_many_clients\"}"), 2u);
}

TEST(HttpServerWs, BadStreamQueryIs400) {
  Fixture f;
  auto r = behave::test::upgrade_request(f.port(), "/v1/frames?stream=a%20b");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(json::parse(r.body).value("code", ""), "bad_stream");
  EXPECT_EQ(behave::test::upgrade_request(f.port(), "/v1/frames?stream=").status, 400);
  EXPECT_EQ(behave::test::upgrade_request(f.port(), "/v1/frames?stream=" + std::string(33, 'a')).status, 400);
}

TEST(HttpServerWs, SubscriberGetsCurrentHelloThenFramesInOrder) {
  Fixture f;
  WsClient early;
  ASSERT_TRUE(early.connect(f.port(), "/v1/frames?stream=mic"));
  json h = parse(early.read());  // the id does not exist yet
  EXPECT_EQ(h["type"], "hello");
  EXPECT_EQ(h["stream"]["active"], false);
  EXPECT_EQ(h["stream"]["epoch"], 0);

  f.server->stream_hello("mic", hello("mic", 1, true, "mic"), false);
  for (int i = 0; i < 50; ++i) f.server->stream_frame("mic", std::make_shared<const std::string>(frame(i)));
  h = parse(early.read());
  EXPECT_EQ(h["stream"]["epoch"], 1);
  for (int i = 0; i < 50; ++i) ASSERT_EQ(parse(early.read())["seq"], i);

  WsClient late;  // joins mid-stream: the current hello first
  ASSERT_TRUE(late.connect(f.port(), "/v1/frames?stream=mic"));
  h = parse(late.read());
  EXPECT_EQ(h["stream"]["epoch"], 1);
  EXPECT_EQ(h["stream"]["active"], true);
  for (int i = 50; i < 100; ++i) f.server->stream_frame("mic", std::make_shared<const std::string>(frame(i)));
  f.server->stream_frame("other", std::make_shared<const std::string>(frame(999)));  // not ours
  f.server->stream_end("mic", end_msg("mic", 1, "device_lost"));
  for (int i = 50; i < 100; ++i) {
    ASSERT_EQ(parse(early.read())["seq"], i);
    ASSERT_EQ(parse(late.read())["seq"], i);
  }
  EXPECT_EQ(parse(early.read())["type"], "end");
  EXPECT_EQ(parse(late.read())["reason"], "device_lost");

  WsClient after;  // after the end: inactive again
  ASSERT_TRUE(after.connect(f.port(), "/v1/frames?stream=mic"));
  h = parse(after.read());
  EXPECT_EQ(h["stream"]["active"], false);
  // A restart: new epoch hello to everybody.
  f.server->stream_hello("mic", hello("mic", 2, true, "mic"), false);
  EXPECT_EQ(parse(early.read())["stream"]["epoch"], 2);
  EXPECT_EQ(parse(after.read())["stream"]["epoch"], 2);
  EXPECT_FALSE(early.read(0.2));  // nothing else arrived
}

TEST(HttpServerWs, AutoFollowsTheNewestIngestStreamElseMic) {
  Fixture f;
  f.server->stream_hello("mic", hello("mic", 1, true, "mic"), false);
  WsClient a;
  ASSERT_TRUE(a.connect(f.port(), "/v1/frames"));  // default auto
  EXPECT_EQ(parse(a.read())["stream"]["id"], "mic");
  f.server->stream_frame("mic", std::make_shared<const std::string>(frame(1)));
  EXPECT_EQ(parse(a.read())["seq"], 1);

  f.server->stream_hello("tts", hello("tts", 1), true);
  EXPECT_EQ(parse(a.read())["stream"]["id"], "tts");
  f.server->stream_frame("mic", std::make_shared<const std::string>(frame(2)));  // no longer followed
  f.server->stream_frame("tts", std::make_shared<const std::string>(frame(3)));
  EXPECT_EQ(parse(a.read())["seq"], 3);

  f.server->stream_hello("udp-7", hello("udp-7", 1, true, "udp"), true);
  EXPECT_EQ(parse(a.read())["stream"]["id"], "udp-7");
  f.server->stream_hello("tts", hello("tts", 1), true);  // re-announcement (same epoch): no reorder
  f.server->stream_frame("udp-7", std::make_shared<const std::string>(frame(4)));
  EXPECT_EQ(parse(a.read())["seq"], 4);

  WsClient b;  // a late auto subscriber starts at the current target
  ASSERT_TRUE(b.connect(f.port(), "/v1/frames?stream=auto"));
  EXPECT_EQ(parse(b.read())["stream"]["id"], "udp-7");

  f.server->stream_end("udp-7", end_msg("udp-7", 1));
  for (WsClient* c : {&a, &b}) {
    EXPECT_EQ(parse(c->read())["type"], "end");
    EXPECT_EQ(parse(c->read())["stream"]["id"], "tts");  // back to the previous ingest stream
  }
  f.server->stream_end("tts", end_msg("tts", 1));
  EXPECT_EQ(parse(a.read())["type"], "end");
  json h = parse(a.read());
  EXPECT_EQ(h["stream"]["id"], "mic");
  EXPECT_EQ(h["stream"]["epoch"], 1);
  f.server->stream_end("mic", end_msg("mic", 1));
  EXPECT_EQ(parse(a.read())["type"], "end");
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/frames"));
  h = parse(c.read());
  EXPECT_EQ(h["stream"]["id"], "mic");
  EXPECT_EQ(h["stream"]["active"], false);
}

TEST(HttpServerWs, SubscriberDataGetsUnexpectedMessage) {
  Fixture f;
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/frames?stream=mic"));
  EXPECT_EQ(parse(c.read())["type"], "hello");
  ASSERT_TRUE(c.send_text(R"({"type":"start"})"));
  const json e = expect_error(c, "unexpected_message");
  EXPECT_EQ(e["message"], "subscribers send no data but {\"type\":\"style\"} messages");
  const std::uint8_t b[4] = {1, 2, 3, 4};
  ASSERT_TRUE(c.send_binary(b, 4));
  expect_error(c, "unexpected_message");
  f.server->stream_hello("mic", hello("mic", 1, true, "mic"), false);
  EXPECT_EQ(parse(c.read())["stream"]["epoch"], 1);  // still connected
}

TEST(HttpServerWs, StalledSubscriberDoesNotDelayAFastOne) {
  Fixture f;
  constexpr int kFrames = 300;
  constexpr std::size_t kPad = 32 * 1024;  // 9.6 MB in all: more than the socket buffers hold
  WsClient slow, fast;
  ASSERT_TRUE(slow.connect(f.port(), "/v1/frames?stream=mic", {}, 5, 4096));
  ASSERT_TRUE(fast.connect(f.port(), "/v1/frames?stream=mic"));
  EXPECT_EQ(parse(fast.read())["type"], "hello");
  f.server->stream_hello("mic", hello("mic", 1, true, "mic"), false);
  EXPECT_EQ(parse(fast.read())["stream"]["epoch"], 1);
  const auto t0 = std::chrono::steady_clock::now();
  int got = 0;
  for (int i = 0; i < kFrames; ++i) {
    f.server->stream_frame("mic", std::make_shared<const std::string>(frame(i, kPad)));
    if (i % 10 == 9) {  // paced like a real stream: the fast client keeps up, its queue never fills
      for (; got <= i; ++got) ASSERT_EQ(seq_of(fast.read(5)), got);
    }
  }
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(got, kFrames);
  EXPECT_LT(elapsed, 10.0);
  const auto dropped = metric(f.port(), "behave_frames_dropped_total{output=\"ws\"}");
  EXPECT_GT(dropped, 0u);
  EXPECT_LT(dropped, static_cast<std::uint64_t>(kFrames));
  // The slow one now reads: hello(s), then increasing seqs with gaps, ending with the newest frame.
  int last = -1, frames_seen = 0;
  for (;;) {
    const auto m = slow.read(3);
    if (!m) break;
    const int seq = seq_of(m);
    if (seq < 0) continue;  // hello
    ASSERT_GT(seq, last);
    last = seq;
    ++frames_seen;
    if (seq == kFrames - 1) break;
  }
  EXPECT_EQ(last, kFrames - 1);
  EXPECT_EQ(static_cast<std::uint64_t>(frames_seen), kFrames - dropped);
}

TEST(HttpServerWs, PingsKeepReadersAliveAndSilentPeersAreDropped) {
  auto o = test_options();
  o.ping_interval_s = 0.1;
  o.dead_after_s = 0.5;
  Fixture f(o);
  WsClient reader, silent;
  ASSERT_TRUE(reader.connect(f.port(), "/v1/frames"));
  ASSERT_TRUE(silent.connect(f.port(), "/v1/frames"));
  // `reader` keeps reading (its client answers pings); `silent` runs nothing, so never pongs.
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 1.5s) reader.read(0.05);
  EXPECT_FALSE(reader.closed());
  EXPECT_EQ(metric(f.port(), "behave_ws_clients"), 1u);
  EXPECT_TRUE(silent.wait_closed(2));
  EXPECT_EQ(silent.close_code(), 0);  // dropped, no close handshake
}

// ---------------------------------------------------------------- ingest

TEST(HttpServerIngest, StartAckAudioAsFloatsStop) {
  Fixture f;
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":24000,"format":"s16le","channels":2,"stream":"tts"})"));
  json h = parse(c.read());
  ASSERT_EQ(h.value("type", ""), "hello") << h.dump();
  EXPECT_EQ(h["stream"]["id"], "tts");
  EXPECT_EQ(h["stream"]["epoch"], 1);
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    ASSERT_EQ(f.handler.starts.size(), 1u);
    const auto& s = f.handler.starts[0].second;
    EXPECT_EQ(s.sample_rate, 24000u);
    EXPECT_EQ(s.format, PcmFormat::s16le);
    EXPECT_EQ(s.channels, 2u);
    EXPECT_TRUE(s.frames);
  }
  const auto pcm = s16({32767, -32767, 16384, 0, -32768, -32768});
  ASSERT_TRUE(c.send_binary(pcm.data(), pcm.size()));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() == 1; }));
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    const auto& a = f.handler.audio[0];
    ASSERT_EQ(a.size(), 3u);
    EXPECT_FLOAT_EQ(a[0], 0.0f);
    EXPECT_FLOAT_EQ(a[1], 16384.0f / 32767.0f / 2);
    EXPECT_FLOAT_EQ(a[2], -32768.0f / 32767.0f);  // q/32767, as features/audio.cpp
  }
  // Frames of its own stream come back on the same socket (ingest_frame: as soon as computed);
  // the subscribers' copies (stream_frame, at their release time) and other streams do not.
  f.server->ingest_frame("tts", std::make_shared<const std::string>(frame(0)));
  f.server->stream_frame("tts", std::make_shared<const std::string>(frame(98)));
  f.server->ingest_frame("mic", std::make_shared<const std::string>(frame(77)));
  f.server->stream_frame("mic", std::make_shared<const std::string>(frame(78)));
  f.server->ingest_frame("tts", std::make_shared<const std::string>(frame(1)));
  EXPECT_EQ(parse(c.read())["seq"], 0);
  EXPECT_EQ(parse(c.read())["seq"], 1);

  ASSERT_TRUE(c.send_text(R"({"type":"stop"})"));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 1; }));
  EXPECT_EQ(f.handler.stop_reasons()[0], "stop");
  // The flush arrives after stop: still delivered, then end (the subscribers' end is not the
  // client's).
  f.server->ingest_frame("tts", std::make_shared<const std::string>(frame(2)));
  f.server->stream_end("tts", end_msg("tts", 1, "idle"));
  f.server->ingest_end("tts", end_msg("tts", 1));
  EXPECT_EQ(parse(c.read())["seq"], 2);
  const json end = parse(c.read());
  EXPECT_EQ(end["type"], "end");
  EXPECT_EQ(end["reason"], "stop");

  // A second stream on the same socket: f32, mono, default id ws-<n>.
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"f32le"})"));
  h = parse(c.read());
  const std::string id = h["stream"]["id"];
  EXPECT_EQ(id.rfind("ws-", 0), 0u) << id;
  const auto fl = f32({0.5f, -0.25f, 1.0f});
  ASSERT_TRUE(c.send_binary(fl.data(), fl.size()));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() == 2; }));
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    EXPECT_EQ(f.handler.audio[1], (std::vector<float>{0.5f, -0.25f, 1.0f}));
  }
  f.server->ingest_frame("tts", std::make_shared<const std::string>(frame(50)));  // old id: not any more
  f.server->ingest_frame(id, std::make_shared<const std::string>(frame(3)));
  EXPECT_EQ(parse(c.read())["seq"], 3);
  c.close();
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 2; }));
  EXPECT_EQ(f.handler.stop_reasons()[1], "disconnect");
}

// /v1/ingest?stream=<id>: the connection's streams take that id (a load balancer routed the
// connection by it); a start that names another id is refused; a bad or reserved id is 400.
TEST(HttpServerIngest, TheUrlsStreamIdIsTheDefaultAndTheOnlyIdAllowed) {
  Fixture f;
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest?stream=agent-7")) << c.error();
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"other"})"));
  json e = parse(c.read());
  EXPECT_EQ(e.value("code", ""), "bad_start") << e.dump();
  EXPECT_NE(e.value("message", "").find("differs from the URL's stream=agent-7"), std::string::npos) << e.dump();
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  json h = parse(c.read());
  ASSERT_EQ(h.value("type", ""), "hello") << h.dump();
  EXPECT_EQ(h["stream"]["id"], "agent-7");
  ASSERT_TRUE(c.send_text(R"({"type":"stop"})"));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 1; }));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"agent-7"})"));
  EXPECT_EQ(parse(c.read()).value("type", ""), "hello") << "naming the URL's id is fine";
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    ASSERT_EQ(f.handler.starts.size(), 2u);
    EXPECT_EQ(f.handler.starts[0].second.stream_id, "agent-7");
    EXPECT_EQ(f.handler.starts[1].second.stream_id, "agent-7");
  }
  for (const char* bad : {"/v1/ingest?stream=a%20b", "/v1/ingest?stream=", "/v1/ingest?stream=auto", "/v1/ingest?stream=mic",
                          "/v1/ingest?stream=ws-3"}) {
    const auto r = behave::test::upgrade_request(f.port(), bad);
    EXPECT_EQ(r.status, 400) << bad;
    EXPECT_EQ(json::parse(r.body, nullptr, false).value("code", ""), "bad_stream") << bad << " " << r.body;
  }
}

// set_draining(): new ingest connections get 503 "draining" with Retry-After, a start on an open
// connection gets the error "draining" and opens nothing, open streams and subscribers go on;
// /livez answers throughout. ingest_full() follows the ingest slots.
TEST(HttpServerIngest, DrainingRefusesNewStreamsAndKeepsTheOpenOnes) {
  auto o = test_options();
  o.max_ingest = 2;
  Fixture f(o);
  EXPECT_FALSE(f.server->ingest_full());
  WsClient open, idle, sub;
  ASSERT_TRUE(open.connect(f.port(), "/v1/ingest?stream=s1"));
  ASSERT_TRUE(open.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  ASSERT_EQ(parse(open.read()).value("type", ""), "hello");
  ASSERT_TRUE(idle.connect(f.port(), "/v1/ingest"));
  EXPECT_TRUE(f.server->ingest_full()) << "both ingest slots taken";
  f.server->set_draining();
  ASSERT_TRUE(idle.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  EXPECT_EQ(parse(idle.read()).value("code", ""), "draining");
  idle.close();
  ASSERT_TRUE(eventually([&] { return !f.server->ingest_full(); }));
  const auto r = behave::test::upgrade_request(f.port(), "/v1/ingest");
  EXPECT_EQ(r.status, 503);
  EXPECT_EQ(r.header("retry-after"), "5");
  EXPECT_EQ(json::parse(r.body).value("code", ""), "draining");
  EXPECT_TRUE(sub.connect(f.port(), "/v1/frames?stream=s1")) << "subscribers are still welcome";
  const auto pcm = s16({1000, 2000});
  ASSERT_TRUE(open.send_binary(pcm.data(), pcm.size()));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() == 1; })) << "the open stream goes on";
  EXPECT_EQ(behave::test::http_get(f.port(), "/livez").status, 200);
  EXPECT_EQ(behave::test::http_get(f.port(), "/livez").body, R"({"status":"alive"})");
  EXPECT_EQ(metric(f.port(), "behave_ws_refused_total{reason=\"draining\"}"), 1u);
  EXPECT_EQ(metric(f.port(), "behave_ingest_errors_total{code=\"draining\"}"), 1u);
  std::lock_guard<std::mutex> lk(f.handler.mu);
  EXPECT_EQ(f.handler.starts.size(), 1u) << "the refused start never reached the daemon";
}

TEST(HttpServerIngest, FramesFalseStillGetsHelloAndEnd) {
  Fixture f;
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"quiet","frames":false})"));
  EXPECT_EQ(parse(c.read())["type"], "hello");
  f.server->ingest_frame("quiet", std::make_shared<const std::string>(frame(0)));
  ASSERT_TRUE(c.send_text(R"({"type":"stop"})"));
  f.server->ingest_end("quiet", end_msg("quiet", 1));
  EXPECT_EQ(parse(c.read())["type"], "end");
}

TEST(HttpServerIngest, EveryErrorOfTheTable) {
  Fixture f;
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
  const std::uint8_t two[2] = {0, 0};
  ASSERT_TRUE(c.send_binary(two, 2));
  expect_error(c, "not_started");
  ASSERT_TRUE(c.send_text(R"({"type":"stop"})"));
  expect_error(c, "not_started");
  ASSERT_TRUE(c.send_text("{nope"));
  expect_error(c, "bad_json");
  ASSERT_TRUE(c.send_text("[1,2]"));
  expect_error(c, "bad_json");
  // The strict reader: a number that overflows a double and a repeated key are bad JSON too (the
  // overflow used to escape the parser and leave the session without a reply).
  ASSERT_TRUE(c.send_text(R"({"type":"start","format":"s16le","sample_rate":1e400})"));
  EXPECT_NE(expect_error(c, "bad_json").value("message", "").find("number overflow"), std::string::npos);
  ASSERT_TRUE(c.send_text(R"({"type":"start","type":"stop"})"));
  EXPECT_NE(expect_error(c, "bad_json").value("message", "").find("duplicate key"), std::string::npos);
  ASSERT_TRUE(c.send_text(R"({"type":"dance"})"));
  expect_error(c, "unknown_type");
  ASSERT_TRUE(c.send_text(R"({"sample_rate":16000})"));
  expect_error(c, "unknown_type");
  const std::pair<const char*, const char*> bad_starts[] = {
      {R"({"type":"start","format":"s16le"})", "sample_rate"},
      {R"({"type":"start","sample_rate":7999,"format":"s16le"})", "sample_rate"},
      {R"({"type":"start","sample_rate":16000.5,"format":"s16le"})", "sample_rate"},
      {R"({"type":"start","sample_rate":"16000","format":"s16le"})", "sample_rate"},
      {R"({"type":"start","sample_rate":16000})", "format"},
      {R"({"type":"start","sample_rate":16000,"format":"s24le"})", "format"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","channels":9})", "channels"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","channels":0})", "channels"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"a b"})", "stream"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"auto"})", "stream"},
      // The names of other sources' streams: no ingest client can take them over.
      {R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"mic"})", "\"mic\" is reserved (it names the microphone)"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"udp-60"})", "\"udp-60\" is reserved (udp-<n> names UDP ingest stream n)"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"ws-3"})", "\"ws-3\" is reserved (ws-<n> names the default stream of WebSocket ingest session n)"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","frames":1})", "frames"},
      {R"({"type":"start","sample_rate":16000,"format":"s16le","rate":1})", "rate"},
  };
  for (const auto& [msg, field] : bad_starts) {
    ASSERT_TRUE(c.send_text(msg));
    const json e = expect_error(c, "bad_start");
    EXPECT_NE(e.value("message", "").find(field), std::string::npos) << msg << " → " << e.dump();
  }
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    EXPECT_TRUE(f.handler.starts.empty());  // never reached the daemon
  }
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"s"})"));
  EXPECT_EQ(parse(c.read())["type"], "hello");
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  expect_error(c, "already_started");
  std::vector<std::uint8_t> odd(1023, 0);
  ASSERT_TRUE(c.send_binary(odd.data(), odd.size()));
  json e = expect_error(c, "bad_length");
  EXPECT_EQ(e["message"], "1023 bytes, not a multiple of 2");
  ASSERT_TRUE(c.send_binary(odd.data(), 0));
  expect_error(c, "bad_length");
  EXPECT_EQ(f.handler.audio_count(), 0u);  // discarded
  ASSERT_TRUE(c.send_text(R"({"type":"stop"})"));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 1; }));
  f.server->ingest_end("s", end_msg("s", 1));
  EXPECT_EQ(parse(c.read())["type"], "end");

  // f32: non-finite discarded, clipping reported once per stream.
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"f32le","stream":"s"})"));
  EXPECT_EQ(parse(c.read())["stream"]["epoch"], 2);
  const auto nan = f32({0.1f, std::numeric_limits<float>::quiet_NaN()});
  ASSERT_TRUE(c.send_binary(nan.data(), nan.size()));
  expect_error(c, "nonfinite_samples");
  EXPECT_EQ(f.handler.audio_count(), 0u);
  const auto loud = f32({2.0f, -3.0f, 0.5f});
  ASSERT_TRUE(c.send_binary(loud.data(), loud.size()));
  e = expect_error(c, "clipped_samples");
  EXPECT_NE(e.value("message", "").find('2'), std::string::npos);
  ASSERT_TRUE(c.send_binary(loud.data(), loud.size()));  // clipped again: not reported again
  ASSERT_TRUE(c.send_binary(odd.data(), 6));
  expect_error(c, "bad_length");  // the next message is this one, not a second clipped_samples
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() == 2; }));
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    EXPECT_EQ(f.handler.audio[0], (std::vector<float>{1.0f, -1.0f, 0.5f}));
  }
  EXPECT_EQ(metric(f.port(), "behave_ingest_errors_total{code=\"bad_start\"}"), 15u);
  EXPECT_EQ(metric(f.port(), "behave_ingest_errors_total{code=\"clipped_samples\"}"), 2u);
  EXPECT_EQ(metric(f.port(), "behave_ingest_errors_total{code=\"bad_length\"}"), 3u);
  EXPECT_EQ(metric(f.port(), "behave_ingest_clipped_samples_total"), 4u);
  EXPECT_FALSE(c.closed());
}

TEST(HttpServerIngest, RefusalsFromTheDaemon) {
  Fixture f;
  f.handler.start_reply = "stream_busy";
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"tts"})"));
  json e = expect_error(c, "stream_busy");
  EXPECT_EQ(e["message"], "refused by the test");
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    f.handler.start_reply = "too_many_streams";
  }
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  expect_error(c, "too_many_streams");
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    f.handler.start_reply.clear();
  }
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));  // may retry
  EXPECT_EQ(parse(c.read())["type"], "hello");
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    f.handler.start_reply = "internal";
  }
  ASSERT_TRUE(c.send_text(R"({"type":"stop"})"));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  expect_error(c, "internal", true);
  EXPECT_TRUE(c.wait_closed(3));
  EXPECT_EQ(c.close_code(), 1011);
}

// A client that dies in the middle of a binary message: the session ends at once (the daemon is
// told "disconnect"), and its connection and ingest slots are free again; nothing waits for
// ws.dead_after_s.
TEST(HttpServerIngest, AClientDroppingMidMessageFreesItsSlotAtOnce) {
  auto o = test_options();
  o.max_ingest = 1;
  o.dead_after_s = 30;
  Fixture f(o);
  for (int round = 0; round < 3; ++round) {  // the one slot is reused each time
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(behave::test::ws_drop_mid_message(f.port(), "/v1/ingest",
                                                  R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"d)" +
                                                      std::to_string(round) + R"("})",
                                                  4000, 1000));
    ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == static_cast<std::size_t>(round + 1); }, 3))
        << "round " << round;
    EXPECT_EQ(f.handler.stop_reasons().back(), "disconnect");
    EXPECT_TRUE(eventually([&] { return metric(f.port(), "behave_ws_ingest_clients") == 0; }, 1.0));
    EXPECT_TRUE(eventually([&] { return metric(f.port(), "behave_ws_clients") == 0; }, 1.0));
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  }
  EXPECT_EQ(f.handler.audio_count(), 0u);  // the partial message was never delivered
  WsClient c;  // and a new client gets the slot
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest")) << c.error();
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"later"})"));
  EXPECT_EQ(parse(c.read()).value("type", ""), "hello");
}

TEST(HttpServerIngest, MessageTooLargeIsFatal1009) {
  auto o = test_options();
  o.max_text_bytes = 256;
  o.max_message_bytes = 1024;
  Fixture f(o);
  {
    WsClient c;
    ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
    ASSERT_TRUE(c.send_text(std::string(255, ' ') + "x"));  // at the limit: just bad JSON
    expect_error(c, "bad_json");
    ASSERT_TRUE(c.send_text(std::string(257, ' ')));
    const json e = expect_error(c, "message_too_large", true);
    EXPECT_NE(e.value("message", "").find("256"), std::string::npos);
    EXPECT_TRUE(c.wait_closed(3));
    EXPECT_EQ(c.close_code(), 1009);
  }
  {
    WsClient c;
    ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
    ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
    EXPECT_EQ(parse(c.read())["type"], "hello");
    std::vector<std::uint8_t> big(1024 * 1024, 0);  // one 1 MiB frame: refused after 1 KiB + a chunk
    c.send_binary(big.data(), big.size(), 3);
    expect_error(c, "message_too_large", true);
    EXPECT_TRUE(c.wait_closed(3));
    EXPECT_EQ(c.close_code(), 1009);
    ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 1; }));
    EXPECT_EQ(f.handler.stop_reasons()[0], "disconnect");
  }
  {
    WsClient c;  // subscribers too
    ASSERT_TRUE(c.connect(f.port(), "/v1/frames"));
    EXPECT_EQ(parse(c.read())["type"], "hello");
    std::vector<std::uint8_t> big(2000, 0);
    ASSERT_TRUE(c.send_binary(big.data(), big.size()));
    expect_error(c, "message_too_large", true);
    EXPECT_TRUE(c.wait_closed(3));
    EXPECT_EQ(c.close_code(), 1009);
  }
  EXPECT_EQ(metric(f.port(), "behave_ws_messages_too_large_total"), 3u);
}

TEST(HttpServerIngest, DisconnectIdleAndNoStreamClose) {
  auto o = test_options();
  o.ingest_idle_s = 0.3;
  o.no_stream_close_s = 0.6;
  Fixture f(o);
  {
    WsClient c;
    ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
    ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
    EXPECT_EQ(parse(c.read())["type"], "hello");
  }  // dropped without a close handshake
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 1; }));
  EXPECT_EQ(f.handler.stop_reasons()[0], "disconnect");

  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  EXPECT_EQ(parse(c.read())["type"], "hello");
  const auto pcm = s16({1, 2});
  ASSERT_TRUE(c.send_binary(pcm.data(), pcm.size()));
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.stops.size() == 2; }, 3));
  EXPECT_EQ(f.handler.stop_reasons()[1], "idle");
  EXPECT_GT(std::chrono::steady_clock::now() - t0, 200ms);
  // Now without a stream: closed (1000) after no_stream_close_s.
  EXPECT_TRUE(c.wait_closed(3));
  EXPECT_EQ(c.close_code(), 1000);
  EXPECT_EQ(f.handler.stop_reasons().size(), 2u);
}

TEST(HttpServerIngest, BackpressurePausesReadingUntilTheBufferDrains) {
  auto o = test_options();
  o.ingest_buffer_s = 1;
  Fixture f(o);
  WsClient c;
  ASSERT_TRUE(c.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(c.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  EXPECT_EQ(parse(c.read())["type"], "hello");
  f.handler.buffered = 5;  // the pipeline is behind
  std::vector<std::uint8_t> pcm(640, 0);
  for (int i = 0; i < 6; ++i) ASSERT_TRUE(c.send_binary(pcm.data(), pcm.size()));
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() >= 1; }));
  std::this_thread::sleep_for(400ms);
  EXPECT_EQ(f.handler.audio_count(), 1u);  // reading paused: the rest waits in TCP buffers
  {
    std::lock_guard<std::mutex> lk(f.handler.mu);
    EXPECT_TRUE(f.handler.stops.empty());  // and it is not idle
  }
  f.handler.buffered = 0.5;  // caught up
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() == 6; }, 3));
  EXPECT_EQ(f.handler.audio_count(), 6u);  // nothing dropped
}

// ---------------------------------------------------------------- shutdown, threads

TEST(HttpServerStop, EndsThenShutdownErrorThenClose1001) {
  Fixture f;
  f.server->stream_hello("mic", hello("mic", 1, true, "mic"), false);
  WsClient sub, ing;
  ASSERT_TRUE(sub.connect(f.port(), "/v1/frames?stream=mic"));
  EXPECT_EQ(parse(sub.read())["stream"]["epoch"], 1);
  ASSERT_TRUE(ing.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(ing.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"tts"})"));
  EXPECT_EQ(parse(ing.read())["type"], "hello");
  f.server->stream_frame("mic", std::make_shared<const std::string>(frame(0)));
  f.server->stream_end("mic", end_msg("mic", 1, "shutdown"));  // the daemon's flush, then stop()
  const auto t0 = std::chrono::steady_clock::now();
  std::thread stopper([&] { f.server->stop(); });
  EXPECT_EQ(parse(sub.read())["seq"], 0);
  EXPECT_EQ(parse(sub.read())["type"], "end");
  const json e = expect_error(sub, "shutdown", true);
  EXPECT_TRUE(sub.wait_closed(3));
  EXPECT_EQ(sub.close_code(), 1001);
  expect_error(ing, "shutdown", true);
  EXPECT_TRUE(ing.wait_closed(3));
  EXPECT_EQ(ing.close_code(), 1001);
  stopper.join();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 3s);
  EXPECT_EQ(f.handler.stop_reasons(), std::vector<std::string>{"shutdown"});
  f.server->stream_frame("mic", std::make_shared<const std::string>(frame(1)));  // ignored, no crash
  f.server->stop();                                                               // idempotent
}

TEST(HttpServerStop, StalledClientIsCutAfterTheGrace) {
  auto o = test_options();
  o.shutdown_grace_s = 0.3;
  Fixture f(o);
  WsClient slow;
  ASSERT_TRUE(slow.connect(f.port(), "/v1/frames?stream=mic", {}, 5, 4096));
  f.server->stream_hello("mic", hello("mic", 1, true, "mic"), false);
  const auto big = std::make_shared<const std::string>(frame(0, 32 * 1024));
  for (int i = 0; i < 200; ++i) f.server->stream_frame("mic", big);
  std::this_thread::sleep_for(300ms);
  const auto t0 = std::chrono::steady_clock::now();
  f.server->stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
}

TEST(HttpServerThreads, FourIoThreadsKeepPerStreamOrder) {
  auto o = test_options();
  o.io_threads = 4;
  o.send_queue = 1000;  // no drops: this test checks ordering
  Fixture f(o);
  constexpr int kSubs = 6, kFrames = 200;
  std::vector<std::unique_ptr<WsClient>> subs;
  for (int i = 0; i < kSubs; ++i) {
    subs.push_back(std::make_unique<WsClient>());
    ASSERT_TRUE(subs.back()->connect(f.port(), i % 2 ? "/v1/frames?stream=a" : "/v1/frames?stream=b"));
    EXPECT_EQ(parse(subs.back()->read())["type"], "hello");
  }
  WsClient ing;  // an ingest session running concurrently
  ASSERT_TRUE(ing.connect(f.port(), "/v1/ingest"));
  ASSERT_TRUE(ing.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"c"})"));
  EXPECT_EQ(parse(ing.read())["type"], "hello");
  f.server->stream_hello("a", hello("a", 1), true);
  f.server->stream_hello("b", hello("b", 1), true);
  std::thread wa([&] {
    for (int i = 0; i < kFrames; ++i) f.server->stream_frame("a", std::make_shared<const std::string>(frame(i)));
  });
  std::thread wb([&] {
    for (int i = 0; i < kFrames; ++i) f.server->stream_frame("b", std::make_shared<const std::string>(frame(i)));
  });
  std::vector<std::uint8_t> pcm(320, 0);
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(ing.send_binary(pcm.data(), pcm.size()));
  wa.join();
  wb.join();
  for (auto& s : subs) {
    EXPECT_EQ(parse(s->read())["type"], "hello");
    for (int i = 0; i < kFrames; ++i) ASSERT_EQ(parse(s->read())["seq"], i);
  }
  ASSERT_TRUE(f.handler.wait([&] { return f.handler.audio.size() == 20; }));
}
