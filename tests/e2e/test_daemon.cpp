// End-to-end tests of the real behaved on loopback: started from a configuration file and
// waited for by readiness (READY=1 on NOTIFY_SOCKET), driven over WebSocket, UDP and ZeroMQ as
// a frontend drives it, stopped with signals. Every wait has a deadline.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <thread>

#include <boost/asio.hpp>
#include <nlohmann/json.hpp>
#include <zmq.hpp>

#include "behave/core/formats.hpp"
#include "behave/features/audio.hpp"
#include "behave/net/udp_audio.hpp"
#include "daemon.hpp"
#include "process.hpp"
#include "wav.hpp"
#include "ws_client.hpp"

using namespace behave::test;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const std::string kSample = std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav";

const std::vector<float>& speech() {
  static const std::vector<float> s = behave::features::load_audio(kSample);
  return s;
}

struct Ports {
  std::uint16_t http = free_port(), zmq = free_port(), udp_in = free_port(true);
};

// A configuration on test ports; `extra` is merged over it.
std::string config(const Ports& p, const json& extra = json::object()) {
  json c = {{"model", "rules"},
            {"http", {{"port", p.http}, {"web_root", "web"}}},
            {"greta", {{"zmq", {{"endpoint", "tcp://127.0.0.1:" + std::to_string(p.zmq)}}}}},
            {"source", {{"mode", "none"}}},
            // Audio sent faster than real time comes back in bursts of hundreds of frames; these
            // tests count every frame, so the per-client queue holds a burst (the stalled-client
            // test sets its own).
            {"ws", {{"send_queue", 2000}}}};
  c.merge_patch(extra);
  return c.dump(2);
}

// Reads messages until `pred` says stop or the deadline passes; returns the JSON messages seen.
std::vector<json> read_until(WsClient& ws, double timeout_s, const std::function<bool(const json&)>& stop) {
  std::vector<json> out;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto left = std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    const auto m = ws.read(std::max(0.01, left));
    if (!m) break;
    out.push_back(json::parse(*m));
    if (stop(out.back())) break;
  }
  return out;
}

void check_frame_values(const json& f) {
  ASSERT_EQ(f["au"].size(), 17u);
  for (const auto& a : f["au"]) {
    EXPECT_GE(a.get<double>(), 0.0);
    EXPECT_LE(a.get<double>(), 5.0);
  }
  for (const auto& h : f["head"]) EXPECT_LE(std::abs(h.get<double>()), M_PI);
  const auto& g = f["gaze"];
  ASSERT_EQ(g.size(), 6u);
  for (int e = 0; e < 2; ++e) {
    const double n = std::hypot(g[3 * e].get<double>(), g[3 * e + 1].get<double>(), g[3 * e + 2].get<double>());
    EXPECT_NEAR(n, 1.0, 2e-4);
  }
}

// Sends `seconds` of the sample speech as s16le 16 kHz, 20 ms per message.
void send_speech(WsClient& ws, double seconds, double pace = 0) {
  const auto& s = speech();
  const std::size_t n = std::min(s.size(), static_cast<std::size_t>(seconds * 16000));
  std::vector<std::int16_t> pcm(320);
  for (std::size_t i = 0; i < n; i += 320) {
    const std::size_t k = std::min<std::size_t>(320, n - i);
    for (std::size_t j = 0; j < k; ++j) pcm[j] = static_cast<std::int16_t>(std::lrint(s[i + j] * 32767.0f));
    ASSERT_TRUE(ws.send_binary(pcm.data(), k * 2)) << ws.error();
    if (pace > 0) std::this_thread::sleep_for(std::chrono::duration<double>(0.02 / pace));
  }
}


// Ingests `seconds` of the sample speech over /v1/ingest as stream `id`, unpaced, then stops;
// returns the frame messages that came back before "end" (empty, with a failure, if the
// connection or the hello failed).
std::vector<json> ingest_frames(std::uint16_t port, const std::string& id, double seconds, double timeout_s) {
  WsClient ws;
  if (!ws.connect(port, "/v1/ingest")) {
    ADD_FAILURE() << ws.error();
    return {};
  }
  EXPECT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":")" + id + R"("})"));
  const json hello = json::parse(ws.read(5).value_or("{}"));
  if (hello.value("type", "") != "hello") {
    ADD_FAILURE() << "no hello: " << hello.dump();
    return {};
  }
  send_speech(ws, seconds);
  EXPECT_TRUE(ws.send_text(R"({"type":"stop"})"));
  std::vector<json> frames;
  for (auto& m : read_until(ws, timeout_s, [](const json& m) { return m["type"] == "end"; }))
    if (m["type"] == "frame") frames.push_back(std::move(m));
  return frames;
}

// Sends samples [from, from + n) of the sample speech as UDP stream 7 from `first_sample` on,
// 20 ms per datagram, START on the first (if `start`), END on the last (if `end`).
void send_udp_speech(boost::asio::ip::udp::socket& sock, std::uint16_t port, std::size_t from, std::size_t n,
                     std::uint64_t first_sample, std::uint32_t& seq, bool start, bool end) {
  const boost::asio::ip::udp::endpoint to(boost::asio::ip::make_address("127.0.0.1"), port);
  const auto& s = speech();
  std::vector<std::int16_t> pcm(320);
  for (std::size_t i = 0; i < n; i += 320, ++seq) {
    for (std::size_t j = 0; j < 320; ++j) pcm[j] = static_cast<std::int16_t>(std::lrint(s[from + i + j] * 32767.0f));
    behave::net::UdpAudioHeader h;
    h.flags = (start && i == 0 ? behave::net::kUdpFlagStart : 0) | (end && i + 320 >= n ? behave::net::kUdpFlagEnd : 0);
    h.stream_id = 7;
    h.seq = seq;
    h.sample_rate = 16000;
    h.sample_count = 320;
    h.first_sample = first_sample + i;
    const auto dg = behave::net::encode_udp_audio(h, reinterpret_cast<const std::uint8_t*>(pcm.data()), 640);
    sock.send_to(boost::asio::buffer(dg), to);
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

}  // namespace

TEST(DaemonE2E, AFileSourceSubscriberGetsHelloThenFramesAt30Fps) {
  Ports p;
  Daemon d(config(p, {{"source", {{"mode", "file"}, {"file", {{"path", kSample}, {"loop", true}, {"paced", true}}}}}}));
  WsClient ws;
  ASSERT_TRUE(ws.connect(p.http, "/v1/frames")) << ws.error();
  const auto first = ws.read(5);
  ASSERT_TRUE(first);
  const json hello = json::parse(*first);
  EXPECT_EQ(hello["type"], "hello");
  EXPECT_EQ(hello["stream"]["id"], "mic");
  EXPECT_EQ(hello["stream"]["source"], "file");
  EXPECT_EQ(hello["stream"]["active"], true);
  EXPECT_EQ(hello["model"], "rules");
  EXPECT_GT(hello["latency_s"].get<double>(), 0.1);
  // The first frame comes D after the stream started; from then on, 30 per second.
  const auto firstframe = ws.read(5);
  ASSERT_TRUE(firstframe);
  const auto t0 = std::chrono::steady_clock::now();
  auto msgs = read_until(ws, 3.0, [](const json&) { return false; });
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  msgs.insert(msgs.begin(), json::parse(*firstframe));
  ASSERT_GT(msgs.size(), 10u);
  std::int64_t last = -1;
  for (const auto& m : msgs) {
    ASSERT_EQ(m["type"], "frame") << m.dump();
    const auto seq = m["seq"].get<std::int64_t>();
    EXPECT_GT(seq, last);
    EXPECT_NEAR(m["t"].get<double>(), (seq + 0.5) / 30.0, 1e-6);
    last = seq;
    check_frame_values(m);
  }
  // 30 fps, paced by the audio clock (±4 frames: frames leave in hops of 9 at most).
  EXPECT_NEAR(static_cast<double>(msgs.size()), 30.0 * secs, 4.0) << secs << " s";
  EXPECT_EQ(msgs.back()["seq"].get<std::int64_t>() - msgs.front()["seq"].get<std::int64_t>() + 1,
            static_cast<std::int64_t>(msgs.size()))
      << "no gap in seq";
  // The viewer page, its audio (the file source's WAV, for the viewer's sync) and the health
  // endpoint are served on the same port.
  EXPECT_EQ(http_get(p.http, "/healthz").status, 200);
  const HttpResult page = http_get(p.http, "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.body.find("viewer.js"), std::string::npos);
  const HttpResult audio = http_get(p.http, "/v1/audio");
  EXPECT_EQ(audio.status, 200);
  EXPECT_EQ(audio.header("content-type"), "audio/wav");
  EXPECT_EQ(audio.body.substr(0, 4), "RIFF");
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0) << d.log();
  EXPECT_NE(d.log().find("stopped"), std::string::npos);
}

TEST(DaemonE2E, AudioIngestedOverWebSocketComesBackAsFramesThenEnd) {
  Ports p;
  Daemon d(config(p));
  WsClient sub;
  ASSERT_TRUE(sub.connect(p.http, "/v1/frames?stream=tts")) << sub.error();
  const auto inactive = json::parse(sub.read(5).value_or("{}"));
  EXPECT_EQ(inactive["stream"]["active"], false);

  WsClient ws;
  ASSERT_TRUE(ws.connect(p.http, "/v1/ingest")) << ws.error();
  ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"tts"})"));
  const json ack = json::parse(ws.read(5).value_or("{}"));
  ASSERT_EQ(ack["type"], "hello") << ack.dump();
  EXPECT_EQ(ack["stream"]["id"], "tts");
  EXPECT_EQ(ack["stream"]["source"], "ws");
  send_speech(ws, 3.0);
  ASSERT_TRUE(ws.send_text(R"({"type":"stop"})"));
  const auto back = read_until(ws, 20, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(back.empty());
  ASSERT_EQ(back.back()["type"], "end");
  std::size_t frames = 0;
  for (const auto& m : back)
    if (m["type"] == "frame") {
      ASSERT_EQ(m["seq"].get<std::size_t>(), frames);
      check_frame_values(m);
      ++frames;
    }
  // protocols.md §1.3: N = floor(n·30/16000) frames precede end (3 s → 90).
  EXPECT_EQ(frames, 90u);
  EXPECT_EQ(back.back()["frames"].get<std::size_t>(), 90u);
  EXPECT_EQ(back.back()["reason"], "stop");
  // The subscriber of that id saw the same frames, released at 30 fps on the daemon's clock
  // although the audio came faster than real time (the ingest client got them as computed): 90
  // frames span at least 89/30 s (a loaded machine can only make the span longer).
  std::vector<json> sub_frames;
  std::vector<double> arrival;
  const auto t0 = std::chrono::steady_clock::now();
  for (const auto& m : read_until(sub, 10, [&](const json& m) {
         if (m["type"] == "frame") arrival.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
         return m["type"] == "end";
       }))
    if (m["type"] == "frame") sub_frames.push_back(m);
  ASSERT_EQ(sub_frames.size(), 90u);
  for (std::size_t k = 0, i = 0; k < back.size(); ++k)
    if (back[k]["type"] == "frame") {
      EXPECT_EQ(back[k], sub_frames[i++]);
    }
  EXPECT_GE(arrival.back() - arrival.front(), 89.0 / 30.0 - 0.05) << "frames were not paced";
  d.signal(SIGINT);
  EXPECT_EQ(d.wait(), 0) << d.log();
}

// Where the time goes (/metrics), with the bundled network: the CPU of every stage, the audio they
// processed, the process's own CPU and memory under Prometheus's names.
TEST(DaemonE2E, MetricsTellTheCpuOfEveryStage) {
  Ports p;
  Daemon d(config(p, {{"model", "models/default"}}));
  WsClient ws;
  ASSERT_TRUE(ws.connect(p.http, "/v1/ingest")) << ws.error();
  ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"tts"})"));
  ASSERT_EQ(json::parse(ws.read(5).value_or("{}"))["type"], "hello");
  send_speech(ws, 3.0);
  ASSERT_TRUE(ws.send_text(R"({"type":"stop"})"));
  const auto back = read_until(ws, 20, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(back.empty());
  ASSERT_EQ(back.back()["type"], "end");
  // The subscribers' release of the last frames may still be under way: wait until the release
  // stage has counted CPU (every series exists from the start, at 0).
  const auto released = [&] {
    const std::string m = http_get(p.http, "/metrics").body;
    const std::string series = "\nbehave_stage_cpu_seconds_total{stage=\"release\"} ";
    const auto at = m.find(series);
    return at != std::string::npos && std::stod(m.substr(at + series.size())) > 0;
  };
  for (int i = 0; i < 100 && !released(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  // Where the time went (/metrics): the CPU of every stage, the audio they processed, the
  // process's own CPU and memory under Prometheus's names.
  const std::string metrics = http_get(p.http, "/metrics").body;
  const auto value = [&](const std::string& series) {
    const auto at = metrics.find("\n" + series + " ");
    return at == std::string::npos ? -1.0 : std::stod(metrics.substr(at + series.size() + 2));
  };
  EXPECT_NEAR(value("behave_audio_seconds_total"), 3.0, 1e-6) << metrics;
  double stages = 0;
  for (const char* st : {"features", "inference", "postprocess", "serialise", "release"}) {
    const double v = value(std::string("behave_stage_cpu_seconds_total{stage=\"") + st + "\"}");
    EXPECT_GT(v, 0) << st << "\n" << metrics;
    stages += v;
  }
  const double cpu = value("process_cpu_seconds_total");
  EXPECT_GT(cpu, stages) << "the stages' CPU is part of the process's";
  EXPECT_GT(value("process_resident_memory_bytes"), 20e6);
  d.signal(SIGINT);
  EXPECT_EQ(d.wait(), 0) << d.log();
}

// inference.workers 2 (issue 15): a burst of streams, every one's audio at once, is computed by
// both workers (each takes its share of the streams per pass), and every stream still gets every
// frame; /metrics counts the windows of each worker, which add up to the total.
TEST(DaemonE2E, TwoWorkersShareABurstOfStreams) {
  Ports p;
  Daemon d(config(p, {{"model", "models/default"}, {"inference", {{"workers", 2}, {"torch_threads", 1}}}, {"ws", {{"max_ingest", 8}}}}));
  constexpr int kStreams = 8;
  std::vector<std::unique_ptr<WsClient>> ws;
  for (int k = 0; k < kStreams; ++k) {
    ws.push_back(std::make_unique<WsClient>());
    ASSERT_TRUE(ws.back()->connect(p.http, "/v1/ingest")) << ws.back()->error();
    ASSERT_TRUE(ws.back()->send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"s)" + std::to_string(k) + "\"}"));
    ASSERT_EQ(json::parse(ws.back()->read(5).value_or("{}"))["type"], "hello");
  }
  for (auto& w : ws) send_speech(*w, 3.0);
  for (auto& w : ws) ASSERT_TRUE(w->send_text(R"({"type":"stop"})"));
  for (int k = 0; k < kStreams; ++k) {
    const auto back = read_until(*ws[std::size_t(k)], 30, [](const json& m) { return m["type"] == "end"; });
    ASSERT_FALSE(back.empty());
    ASSERT_EQ(back.back()["type"], "end") << k;
    EXPECT_EQ(back.back()["frames"], 90) << k;
  }
  const std::string metrics = http_get(p.http, "/metrics").body;
  const auto value = [&](const std::string& series) {
    const auto at = metrics.find("\n" + series + " ");
    return at == std::string::npos ? -1.0 : std::stod(metrics.substr(at + series.size() + 2));
  };
  const double w0 = value("behave_worker_windows_total{worker=\"0\"}"), w1 = value("behave_worker_windows_total{worker=\"1\"}");
  EXPECT_GT(w0, 0) << metrics;
  EXPECT_GT(w1, 0) << metrics;
  EXPECT_EQ(w0 + w1, value("behave_windows_total")) << metrics;
  EXPECT_NE(d.log().find("inference: 2 worker(s), LibTorch 1 thread(s)"), std::string::npos) << d.log();
  d.signal(SIGINT);
  EXPECT_EQ(d.wait(), 0) << d.log();
}

// /healthz is 503 "starting" while the workers warm up (the server listens before they do), and
// 200 "ok" from READY=1 on: a probe or a load balancer never sends streams to a daemon that is
// still loading. batch_max 48 makes the warm-up long enough (48 batch sizes per worker) for the
// poller to see it.
TEST(DaemonE2E, HealthzSaysStartingUntilReady) {
  Ports p;
  std::atomic<bool> stop{false};
  std::vector<std::pair<int, std::string>> seen;  // (status, "status" field) of every answer
  std::thread poller([&] {
    while (!stop) {
      const HttpResult r = http_get(p.http, "/healthz", {}, 1);
      if (r.status) seen.emplace_back(r.status, json::parse(r.body, nullptr, false).value("status", "?"));
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  std::unique_ptr<Daemon> d;
  try {
    d = std::make_unique<Daemon>(config(p, {{"model", "models/default"}, {"inference", {{"batch_max", 48}}}}));
  } catch (...) {
    stop = true;
    poller.join();
    throw;
  }
  const HttpResult after = http_get(p.http, "/healthz");
  stop = true;
  poller.join();
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front(), std::make_pair(503, std::string("starting"))) << "the first answer, before READY=1";
  for (std::size_t i = 1; i < seen.size(); ++i) {  // starting, then ok: never back
    if (seen[i - 1].first == 200) {
      EXPECT_EQ(seen[i].first, 200) << i;
    }
  }
  EXPECT_EQ(after.status, 200) << after.body;
  EXPECT_EQ(json::parse(after.body)["status"], "ok");
  d->signal(SIGTERM);
  EXPECT_EQ(d->wait(), 0) << d->log();
}

// SIGTERM drains (shutdown.drain_s): /healthz turns 503 "draining" at once (and was 503 "full"
// while both ingest slots were taken), /livez stays 200, a new ingest connection gets 503
// "draining", a stream that goes on sending and stops gets every frame and end "stop", one that
// is still open when drain_s runs out ends with "shutdown", and the daemon exits 0.
TEST(DaemonE2E, SigtermDrainsOpenStreamsThenEndsTheRestWithShutdown) {
  Ports p;
  Daemon d(config(p, {{"ws", {{"max_ingest", 2}}}, {"shutdown", {{"drain_s", 2.0}}}}));
  const auto health = [&] {
    const HttpResult r = http_get(p.http, "/healthz");
    return std::make_pair(r.status, json::parse(r.body, nullptr, false).value("status", "?"));
  };
  EXPECT_EQ(health(), std::make_pair(200, std::string("ok")));
  WsClient a, b;
  ASSERT_TRUE(a.connect(p.http, "/v1/ingest?stream=finisher")) << a.error();
  ASSERT_TRUE(a.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));  // the id from the URL
  const json hello_a = json::parse(a.read(5).value_or("{}"));
  ASSERT_EQ(hello_a["type"], "hello") << hello_a.dump();
  EXPECT_EQ(hello_a["stream"]["id"], "finisher");
  ASSERT_TRUE(b.connect(p.http, "/v1/ingest")) << b.error();
  ASSERT_TRUE(b.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"lingerer"})"));
  ASSERT_EQ(json::parse(b.read(5).value_or("{}"))["type"], "hello");
  EXPECT_EQ(health(), std::make_pair(503, std::string("full"))) << "both ingest slots are taken";
  send_speech(a, 1.0);
  send_speech(b, 1.0);

  const auto sigterm = std::chrono::steady_clock::now();
  d.signal(SIGTERM);
  std::pair<int, std::string> h;
  for (int i = 0; i < 100 && (h = health()).second != "draining"; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(h, std::make_pair(503, std::string("draining")));
  EXPECT_EQ(http_get(p.http, "/livez").status, 200) << "alive while draining: a liveness probe must not restart it";
  const HttpResult refused = upgrade_request(p.http, "/v1/ingest");
  EXPECT_EQ(refused.status, 503) << refused.body;
  EXPECT_NE(refused.body.find("\"draining\""), std::string::npos) << refused.body;
  EXPECT_EQ(refused.header("retry-after"), "5");

  // The finisher goes on for another second, then stops: every frame, then end "stop".
  send_speech(a, 1.0);
  ASSERT_TRUE(a.send_text(R"({"type":"stop"})"));
  const auto back_a = read_until(a, 10, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(back_a.empty());
  EXPECT_EQ(back_a.back()["type"], "end");
  EXPECT_EQ(back_a.back()["reason"], "stop");
  EXPECT_EQ(back_a.back()["frames"], 60);
  // The lingerer sends nothing more: drain_s runs out and it ends with "shutdown".
  const auto back_b = read_until(b, 10, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(back_b.empty());
  EXPECT_EQ(back_b.back()["type"], "end");
  EXPECT_EQ(back_b.back()["reason"], "shutdown");
  EXPECT_EQ(back_b.back()["frames"], 30);
  EXPECT_EQ(d.wait(15), 0) << d.log();
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - sigterm).count();
  EXPECT_GE(took, 2.0) << "the drain waited shutdown.drain_s for the lingerer";
  EXPECT_LT(took, 8.0);
  EXPECT_NE(d.log().find("shutdown.drain_s (2 s) elapsed: ending 1 ingest stream(s)"), std::string::npos) << d.log();
}

// With nothing open, SIGTERM stops at once (the drain waits only for ingest streams), and a
// second SIGTERM cuts a drain short.
TEST(DaemonE2E, SigtermWithoutStreamsStopsAtOnceAndASecondOneCutsTheDrain) {
  Ports p;
  {
    Daemon d(config(p));
    const auto t0 = std::chrono::steady_clock::now();
    d.signal(SIGTERM);
    EXPECT_EQ(d.wait(10), 0) << d.log();
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 3.0);
  }
  Ports q;
  Daemon d(config(q, {{"shutdown", {{"drain_s", 60.0}}}}));
  WsClient ws;
  ASSERT_TRUE(ws.connect(q.http, "/v1/ingest?stream=open")) << ws.error();
  ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})"));
  ASSERT_EQ(json::parse(ws.read(5).value_or("{}"))["type"], "hello");
  send_speech(ws, 0.5);
  const auto t0 = std::chrono::steady_clock::now();
  d.signal(SIGTERM);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(http_get(q.http, "/healthz").status, 503);
  d.signal(SIGTERM);
  const auto back = read_until(ws, 10, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(back.empty());
  EXPECT_EQ(back.back()["reason"], "shutdown");
  EXPECT_EQ(d.wait(10), 0) << d.log();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 6.0);
  EXPECT_NE(d.log().find("SIGTERM again: ending 1 stream(s) now"), std::string::npos) << d.log();
}

TEST(DaemonE2E, AudioIngestedOverUdpProducesFramesForThatStream) {
  Ports p;
  Daemon d(config(p, {{"udp_in", {{"enabled", true}, {"bind", "127.0.0.1:" + std::to_string(p.udp_in)}}}}));
  WsClient sub;
  ASSERT_TRUE(sub.connect(p.http, "/v1/frames?stream=udp-7")) << sub.error();
  (void)sub.read(5);  // the inactive hello
  boost::asio::io_context io;
  boost::asio::ip::udp::socket sock(io, boost::asio::ip::udp::v4());
  std::uint32_t seq = 0;
  send_udp_speech(sock, p.udp_in, 0, 32000, 0, seq, true, true);  // 2 s, START … END
  const auto msgs = read_until(sub, 20, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(msgs.empty());
  EXPECT_EQ(msgs.front()["type"], "hello");
  EXPECT_EQ(msgs.front()["stream"]["source"], "udp");
  std::size_t frames = 0;
  for (const auto& m : msgs) frames += m["type"] == "frame";
  EXPECT_EQ(frames, 60u);
  EXPECT_EQ(msgs.back()["type"], "end");
  const std::string metrics = http_get(p.http, "/metrics").body;
  EXPECT_NE(metrics.find("behave_udp_ingest_packets_total{result=\"ok\"} 100"), std::string::npos) << metrics;
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
}

namespace {
// 2 s of stream 7, then a restart (`restart_at` = the first sample of the second part: 0 with
// START, or a jump past udp_in.max_gap_s), then 2 s more with END: the subscriber must get both
// epochs whole, hello / 60 frames / end each, in that order.
void expect_restart_loses_nothing(bool with_start, std::uint64_t second_first_sample) {
  Ports p;
  Daemon d(config(p, {{"udp_in", {{"enabled", true}, {"bind", "127.0.0.1:" + std::to_string(p.udp_in)}}}}));
  WsClient sub;
  ASSERT_TRUE(sub.connect(p.http, "/v1/frames?stream=udp-7")) << sub.error();
  (void)sub.read(5);  // the inactive hello
  boost::asio::io_context io;
  boost::asio::ip::udp::socket sock(io, boost::asio::ip::udp::v4());
  std::uint32_t seq = 0;
  send_udp_speech(sock, p.udp_in, 0, 32000, 0, seq, true, false);
  send_udp_speech(sock, p.udp_in, 32000, 32000, second_first_sample, seq, with_start, true);
  int ends = 0;
  const auto msgs = read_until(sub, 20, [&](const json& m) { return m["type"] == "end" && ++ends == 2; });
  std::vector<std::string> shape;  // "hello 1", "60 frames", "end 1", ...
  std::size_t run = 0;
  for (const auto& m : msgs) {
    if (m["type"] == "frame") {
      ++run;
      continue;
    }
    if (run) shape.push_back(std::to_string(run) + " frames");
    run = 0;
    if (m["type"] == "hello") shape.push_back("hello " + std::to_string(m["stream"]["epoch"].get<int>()));
    if (m["type"] == "end") shape.push_back("end " + std::to_string(m["epoch"].get<int>()));
  }
  const std::vector<std::string> want = {"hello 1", "60 frames", "end 1", "hello 2", "60 frames", "end 2"};
  EXPECT_EQ(shape, want) << d.log();
  EXPECT_EQ(d.log().find("stream_busy"), std::string::npos) << d.log();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
}
}  // namespace

// A START mid-stream used to open the new epoch while the old one still computed: refused
// with stream_busy, its datagrams counted ok and dropped (no hello, no frames, no end).
TEST(DaemonE2E, AUdpStreamRestartedWithStartLosesNoAudio) { expect_restart_loses_nothing(true, 0); }

// The same for a jump past udp_in.max_gap_s (1 s), which kernel drops cause under load.
TEST(DaemonE2E, AUdpStreamThatJumpsPastMaxGapLosesNoAudio) { expect_restart_loses_nothing(false, 64000); }

// A SIGHUP whose configuration path has become a FIFO without a writer used to block the main
// loop in open(), and SIGTERM with it.
TEST(DaemonE2E, SighupOnAFifoIsRefusedAndSigtermStillStops) {
  Ports p;
  Daemon d(config(p));
  fs::remove(d.config_path());
  ASSERT_EQ(::mkfifo(d.config_path().c_str(), 0600), 0);
  d.signal(SIGHUP);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (d.log().find("not a regular file") == std::string::npos && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_NE(d.log().find("not a regular file"), std::string::npos) << d.log();
  EXPECT_EQ(http_get(p.http, "/healthz").status, 200) << d.log();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(5), 0) << d.log();
}

TEST(DaemonE2E, GretaZeroMqSubscriberGetsHeaderAndDataAsProtocolsSays) {
  Ports p;
  Daemon d(config(p, {{"source", {{"mode", "file"}, {"file", {{"path", kSample}, {"loop", true}, {"paced", true}}}}}}));
  zmq::context_t ctx;
  zmq::socket_t sub(ctx, zmq::socket_type::sub);
  sub.set(zmq::sockopt::subscribe, "");
  sub.set(zmq::sockopt::rcvtimeo, 3000);
  sub.connect("tcp://127.0.0.1:" + std::to_string(p.zmq));
  bool header = false;
  std::vector<std::string> data;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(8);
  while ((!header || data.size() < 40) && std::chrono::steady_clock::now() < deadline) {
    zmq::message_t m;
    if (!sub.recv(m)) break;
    const std::string s = m.to_string();
    if (s.rfind("HEADER:", 0) == 0) {
      EXPECT_EQ(s, behave::core::greta_zmq_header());  // byte for byte
      header = true;
    } else if (header) {
      ASSERT_EQ(s.rfind("DATA:", 0), 0u) << s;
      data.push_back(s.substr(5));
    }
  }
  ASSERT_TRUE(header);
  ASSERT_GE(data.size(), 40u);
  std::int64_t prev = 0;
  for (const auto& line : data) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), 53u) << line;
    const std::int64_t frame = std::stoll(f[0]);
    if (prev) {
      EXPECT_EQ(frame, prev + 1);
    }
    prev = frame;
    char ts[32];
    std::snprintf(ts, sizeof ts, "%.3f", (frame - 1) / 30.0);
    EXPECT_EQ(f[2], ts);
    EXPECT_EQ(f[1], "0");
    EXPECT_EQ(f[3], "1.00");
    EXPECT_EQ(f[4], "1");
    EXPECT_EQ(line.find("e"), std::string::npos) << "no exponent";
    EXPECT_EQ(line.find(" "), std::string::npos);
  }
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
}

// csv_out: an ingested stream is recorded as <id>-<epoch>.openface.csv (a row per frame, as
// sent) and, when it ends, <id>-<epoch>.greta25.csv (resampled to 25 fps: 90 frames → 75 rows).
TEST(DaemonE2E, CsvOutRecordsTheStreamAsOpenFaceAndGreta25Files) {
  Ports p;
  const std::string dir = temp_dir("csvout") + "/rec";  // the daemon creates it
  Daemon d(config(p, {{"csv_out", {{"dir", dir}, {"openface", true}, {"greta25", true}}}}));
  const std::vector<json> frames = ingest_frames(p.http, "tts", 3.0, 20);
  ASSERT_EQ(frames.size(), 90u);

  // The files are complete once the stream's end has been handled: wait for it, with a deadline.
  auto lines_of = [](const fs::path& f) {
    std::vector<std::string> out;
    std::ifstream in(f);
    for (std::string l; std::getline(in, l);) out.push_back(l);
    return out;
  };
  fs::path openface, greta;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline) {
    if (fs::is_directory(dir))
      for (const auto& e : fs::directory_iterator(dir)) {
        const std::string name = e.path().filename().string();
        if (name.rfind("tts-", 0) != 0) continue;
        if (name.ends_with(".openface.csv")) openface = e.path();
        if (name.ends_with(".greta25.csv")) greta = e.path();
      }
    if (!openface.empty() && !greta.empty() && lines_of(openface).size() == 91 && lines_of(greta).size() == 76) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_FALSE(openface.empty()) << "no tts-*.openface.csv in " << dir << "\n" << d.log();
  ASSERT_FALSE(greta.empty()) << "no tts-*.greta25.csv in " << dir;
  const auto of = lines_of(openface);
  ASSERT_EQ(of.size(), 91u);
  // An agent stream (conversation.enabled, the default): the OpenFace columns and its mode.
  EXPECT_EQ(of[0], behave::core::openface_columns() + ",mode");
  for (std::size_t k = 0; k < 90; ++k) {
    std::vector<std::string> f;
    std::stringstream row(of[k + 1]);
    for (std::string c; std::getline(row, c, ',');) f.push_back(c);
    ASSERT_EQ(f.size(), 54u) << of[k + 1];
    EXPECT_EQ(f[0], std::to_string(k + 1));
    EXPECT_EQ(f[53], frames[k]["mode"].get<std::string>()) << "frame " << k;
    // AU01_r … AU45_r are columns 19–35, written with 2 decimals.
    for (std::size_t a = 0; a < 17; ++a)
      EXPECT_NEAR(std::stod(f[19 + a]), frames[k]["au"][a].get<double>(), 0.0051) << "frame " << k << " AU " << a;
  }
  const auto gr = lines_of(greta);
  ASSERT_EQ(gr.size(), 76u);
  EXPECT_EQ(gr[0], behave::core::greta_csv_columns());
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0) << d.log();
  fs::remove_all(fs::path(dir).parent_path());
}

// The CSV recorder on a full disk (RLIMIT_FSIZE, inherited by the daemon): the write error is
// named with the file and the system's reason, counted, the stream's recording stops, and the
// stream itself and the daemon go on (SIGXFSZ used to kill it). A second stream still gets all
// its frames.
TEST(DaemonE2E, CsvRecorderOnAFullDiskStopsAndTheStreamGoesOn) {
  Ports p;
  const std::string dir = temp_dir("csvfull") + "/rec";
  constexpr rlim_t kLimit = 16 * 1024;  // the log stays far below it; 20 s of OpenFace rows (≈ 190 KB) do not
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit lim = old;
  lim.rlim_cur = kLimit;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &lim), 0);
  std::unique_ptr<Daemon> d;
  try {
    d = std::make_unique<Daemon>(config(p, {{"csv_out", {{"dir", dir}, {"openface", true}, {"greta25", false}}},
                                            {"log", {{"level", "warn"}}}}));
  } catch (...) {
    ::setrlimit(RLIMIT_FSIZE, &old);
    throw;
  }
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &old), 0);  // only the daemon keeps the limit
  const std::vector<json> frames = ingest_frames(p.http, "long", 20.0, 30);
  EXPECT_EQ(frames.size(), 600u) << d->log();
  // The recorder gets the frames at 30 fps (the release clock): the limit is reached after ≈ 2 s.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  while (d->log().find("write failed") == std::string::npos && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_NE(d->log().find("long-1.openface.csv: write failed (File too large); recording of this stream stopped"),
            std::string::npos)
      << d->log();
  EXPECT_LE(fs::file_size(dir + "/long-1.openface.csv"), kLimit);
  const std::string metrics = http_get(p.http, "/metrics").body;
  EXPECT_NE(metrics.find("behave_csv_write_errors_total 1"), std::string::npos) << metrics;
  EXPECT_EQ(ingest_frames(p.http, "after", 1.0, 20).size(), 30u);  // the daemon goes on (1 s: ≈ 9 KB of rows)
  EXPECT_EQ(http_get(p.http, "/healthz").status, 200);
  d->signal(SIGTERM);
  EXPECT_EQ(d->wait(), 0) << d->log();
  fs::remove_all(fs::path(dir).parent_path());
}

TEST(DaemonE2E, AStalledSubscriberDoesNotDelayAFastOne) {
  Ports p;
  Daemon d(config(p, {{"ws", {{"send_queue", 60}}}}));
  WsClient stalled, fast;
  ASSERT_TRUE(stalled.connect(p.http, "/v1/frames?stream=long", {}, 5, 4096)) << stalled.error();
  ASSERT_TRUE(fast.connect(p.http, "/v1/frames?stream=long")) << fast.error();
  (void)fast.read(5);  // inactive hello
  WsClient ws;
  ASSERT_TRUE(ws.connect(p.http, "/v1/ingest"));
  ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":"long","frames":false})"));
  ASSERT_EQ(json::parse(ws.read(5).value_or("{}"))["type"], "hello");
  send_speech(ws, 24.0, 4.0);  // 24 s of audio at 4x real time: 720 frames, in bursts of 9
  ASSERT_TRUE(ws.send_text(R"({"type":"stop"})"));
  const auto t0 = std::chrono::steady_clock::now();
  const auto msgs = read_until(fast, 60, [](const json& m) { return m["type"] == "end"; });
  std::size_t frames = 0;
  for (const auto& m : msgs) frames += m["type"] == "frame";
  EXPECT_EQ(frames, msgs.back()["frames"].get<std::size_t>()) << "the fast subscriber lost nothing";
  EXPECT_EQ(frames, 720u);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 30.0);
  // The stalled one never read: what its socket buffers could not take waited in its own
  // bounded queue (oldest frames dropped, counted; the kernel's buffers absorb ~200 KB here, so
  // the count may be 0 — the queue itself is tested in test_net). It is still connected.
  const std::string metrics = http_get(p.http, "/metrics").body;
  EXPECT_NE(metrics.find("behave_frames_dropped_total{output=\"ws\"}"), std::string::npos) << metrics;
  EXPECT_FALSE(stalled.closed());
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
}

TEST(DaemonE2E, BadMessagesGetErrorsWhileTheDaemonKeepsServing) {
  Ports p;
  Daemon d(config(p));
  WsClient ws;
  ASSERT_TRUE(ws.connect(p.http, "/v1/ingest"));
  auto expect_error = [&](const std::string& code) {
    const auto m = ws.read(5);
    ASSERT_TRUE(m) << code;
    const json j = json::parse(*m);
    EXPECT_EQ(j["type"], "error") << j.dump();
    EXPECT_EQ(j["code"], code) << j.dump();
  };
  ASSERT_TRUE(ws.send_text("{not json"));
  expect_error("bad_json");
  ASSERT_TRUE(ws.send_text(R"({"type":"dance"})"));
  expect_error("unknown_type");
  ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":123,"format":"s16le"})"));
  expect_error("bad_start");
  const std::uint8_t odd[3] = {1, 2, 3};
  ASSERT_TRUE(ws.send_binary(odd, 3));
  expect_error("not_started");
  ASSERT_TRUE(ws.send_text(R"({"type":"start","sample_rate":16000,"format":"f32le","stream":"bad"})"));
  ASSERT_EQ(json::parse(ws.read(5).value_or("{}"))["type"], "hello");
  ASSERT_TRUE(ws.send_binary(odd, 3));
  expect_error("bad_length");
  const float nan[2] = {0.1f, std::nanf("")};
  ASSERT_TRUE(ws.send_binary(nan, sizeof nan));
  expect_error("nonfinite_samples");
  // A subscriber that sends data is told so, and stays connected.
  WsClient sub;
  ASSERT_TRUE(sub.connect(p.http, "/v1/frames"));
  (void)sub.read(5);
  ASSERT_TRUE(sub.send_text("hello?"));
  const json e = json::parse(sub.read(5).value_or("{}"));
  EXPECT_EQ(e["code"], "unexpected_message");
  // Everything still works: the stream takes good audio, health is fine.
  std::vector<float> good(1600, 0.01f);
  ASSERT_TRUE(ws.send_binary(good.data(), good.size() * 4));
  ASSERT_TRUE(ws.send_text(R"({"type":"stop"})"));
  const auto back = read_until(ws, 10, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(back.empty());
  EXPECT_EQ(back.back()["type"], "end");
  EXPECT_EQ(http_get(p.http, "/healthz").status, 200);
  const std::string metrics = http_get(p.http, "/metrics").body;
  EXPECT_NE(metrics.find("behave_ingest_errors_total{code=\"bad_json\"} 1"), std::string::npos) << metrics;
  EXPECT_EQ(http_get(p.http, "/nowhere").status, 404);
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
}

TEST(DaemonE2E, SighupWithAnInvalidFileKeepsTheRunningConfiguration) {
  Ports p;
  Daemon d(config(p));
  std::ofstream(d.config_path()) << "{\"http\": {\"port\": \"eighty\"}}";
  d.signal(SIGHUP);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (d.log().find("rejected") == std::string::npos && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_NE(d.log().find("rejected, the running configuration stays"), std::string::npos) << d.log();
  EXPECT_NE(d.log().find("http.port"), std::string::npos) << d.log();
  EXPECT_EQ(http_get(p.http, "/healthz").status, 200) << d.log();  // still serving on the old port
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
}

TEST(DaemonE2E, BadConfigurationsAreRefusedAtStartWithThePath) {
  const std::string dir = temp_dir("badcfg");
  std::ofstream(dir + "/a.json") << R"({"ws": {"max_clients": 0}})";
  RunResult r = run_program("behaved", {"--check-config", dir + "/a.json"});
  EXPECT_EQ(r.exit_code, 3) << "the configuration error status (behaved --help)";
  EXPECT_NE(r.err.find("ws.max_clients"), std::string::npos) << r.err;
  r = run_program("behaved", {"--config", dir + "/a.json"});
  EXPECT_EQ(r.exit_code, 3);
  r = run_program("behaved", {"--print-default-config"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_TRUE(json::accept(r.out)) << r.out;
  std::ofstream(dir + "/b.json") << r.out;
  r = run_program("behaved", {"--check-config", dir + "/b.json"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  fs::remove_all(dir);
}

// Each kind of start-up failure has its own status (behaved --help, systemd/behaved.service's
// RestartPreventExitStatus), and the message names what failed.
TEST(DaemonE2E, StartUpFailuresHaveDistinctExitStatuses) {
  const std::string dir = temp_dir("exits");
  Ports p;
  auto expect_exit = [&](const json& cfg, int status, const std::string& says) {
    std::ofstream(dir + "/c.json") << cfg.dump();
    const RunResult r = run_program("behaved", {"--config", dir + "/c.json"}, 60);
    EXPECT_EQ(r.exit_code, status) << cfg.dump() << "\n" << r.err;
    EXPECT_NE(r.err.find(says), std::string::npos) << r.err;
  };
  EXPECT_EQ(run_program("behaved", {"--no-such-option"}).exit_code, 2);  // usage
  expect_exit(json::parse(config(p, {{"inference", {{"workers", 65}}}})), 3, "inference.workers = 65");
  expect_exit(json::parse(config(p, {{"model", dir + "/no-such.behave"}})), 4, "no-such.behave");
  expect_exit(json::parse(config(p, {{"source", {{"mode", "mic"}, {"mic", {{"device", "no-such-device-xyz"}}}}}})), 5,
              "no-such-device-xyz");
  // An address in use: the HTTP port, then the Greta endpoint.
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor busy(io, {boost::asio::ip::make_address("127.0.0.1"), 0});
  const auto taken = busy.local_endpoint().port();
  expect_exit(json::parse(config(p, {{"http", {{"port", taken}}}})), 6, "127.0.0.1:" + std::to_string(taken));
  expect_exit(json::parse(config(p, {{"greta", {{"zmq", {{"endpoint", "tcp://127.0.0.1:" + std::to_string(taken)}}}}}})), 6,
              "greta.zmq.endpoint");
  const std::string help = run_program("behaved", {"--help"}).out;
  for (const char* s : {"3 a configuration error", "4 a model bundle error", "5 an audio source error", "6 an address cannot be bound"})
    EXPECT_NE(help.find(s), std::string::npos) << help;
  // The unit does not restart on what a restart cannot cure: usage, configuration, model.
  std::ifstream unit(std::string(BEHAVE_SOURCE_DIR) + "/systemd/behaved.service.in");
  const std::string text((std::istreambuf_iterator<char>(unit)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\nRestartPreventExitStatus=2 3 4\n"), std::string::npos);
  fs::remove_all(dir);
}

// model.md §10 invariant, end to end: the sample speech streamed through the daemon (WebSocket
// ingest, as fast as it takes it) gives exactly the frames of the offline tool on the same file
// with the same source and options: `behave generate --smoothing causal --modes` for the bundled
// model, `behave rules --smoothing causal --modes` for the rules teacher (the daemon's streams are
// agents with the conversation layer: modes in every frame, idle behaviour in the silences). Both run the same stream library, so
// every frame, the last ones included (the end padded with silence, protocols.md §1.3), is the
// same message, number for number, and there are floor(n·30/16000) = 741 of them.
void expect_streaming_equals_offline(const std::string& model, const std::vector<std::string>& offline_cmd) {
  const std::string dir = temp_dir("stream_offline");
  std::vector<std::string> args = offline_cmd;
  for (const std::string a : {"--smoothing", "causal", "--modes", "--format", "jsonl", "-q", "-o"}) args.push_back(a);
  args.push_back(dir + "/offline.jsonl");
  RunResult r = run_program("behave", args, 300);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<json> offline;
  {
    std::ifstream in(dir + "/offline.jsonl");
    for (std::string l; std::getline(in, l);) {
      const json j = json::parse(l);
      if (j["type"] == "frame") offline.push_back(j);
    }
  }
  Ports p;
  json c = json::parse(config(p));
  c["model"] = model;
  // Unpaced ingest returns frames in bursts of hundreds: a queue that holds them all (with the
  // default 60 the newest frames win and older ones are dropped, by design).
  c["ws"] = {{"send_queue", 2000}};
  Daemon d(c.dump());
  const std::vector<json> live = ingest_frames(p.http, "file", 30.0, 60);
  EXPECT_EQ(live.size(), 741u);
  ASSERT_EQ(live.size(), offline.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < live.size(); ++i)
    if (live[i] != offline[i] && differ++ < 3) ADD_FAILURE() << "frame " << i << ":\n live    " << live[i] << "\n offline " << offline[i];
  EXPECT_EQ(differ, 0u) << "frames that differ, of " << live.size();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(), 0);
  fs::remove_all(dir);
}

TEST(DaemonE2E, StreamingEqualsOfflineGeneration) {
  const std::string bundle = std::string(BEHAVE_SOURCE_DIR) + "/models/default";
  ASSERT_TRUE(fs::exists(bundle + "/manifest.json")) << "the bundled model (issue 5)";
  expect_streaming_equals_offline(bundle, {"generate", kSample, "-m", bundle});
}

TEST(DaemonE2E, StreamingEqualsOfflineForTheRulesTeacher) {
  expect_streaming_equals_offline("rules", {"rules", kSample});
}
