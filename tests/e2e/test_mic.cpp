// The microphone path for real: a private PulseAudio server (tests/support/pulse.hpp) gives
// behaved a capture device fed with the sample speech; the tests capture at 16 and 48 kHz, lose
// the device (the server killed), stall it (the server frozen), bring it back, and stop the
// daemon with SIGTERM in each state. Goals (issue 14): loss logged within 100 ms, a stall
// detected within 1 s, frames again within 3 s of the device's return (the issue asks 2 s; the
// device's own start-up is 1.0-1.9 s through PulseAudio here, behave adds at most its 0.5 s back-off),
// /healthz degraded with the reason while the device is missing, SIGTERM obeyed within 1 s in
// every state, including a hung sound server.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <functional>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "daemon.hpp"
#include "pulse.hpp"
#include "ws_client.hpp"

using namespace behave::test;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

const std::string kSample = std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav";

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Polls `pred` every 5 ms; the seconds it took, or -1 after timeout_s.
double time_until(const std::function<bool()>& pred, double timeout_s) {
  const auto t0 = Clock::now();
  while (since(t0) < timeout_s) {
    if (pred()) return since(t0);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return -1;
}

std::string mic_config(std::uint16_t port, int rate, double backoff_s = 0.25, double backoff_max_s = 0.5) {
  return json{{"model", "rules"},
              {"http", {{"port", port}, {"web_root", ""}}},
              {"greta", {{"zmq", {{"enabled", false}}}}},
              {"source", {{"mode", "mic"},
                          {"mic", {{"sample_rate", rate}, {"reopen_backoff_s", backoff_s}, {"reopen_backoff_max_s", backoff_max_s}}}}},
              {"log", {{"level", "info"}}}}
      .dump();
}

json health(std::uint16_t port) {
  const auto r = http_get(port, "/healthz", {}, 2);
  return r.status == 200 ? json::parse(r.body, nullptr, false) : json{{"http_status", r.status}};
}

// The mic stream's messages until `stop` or the timeout.
std::vector<json> read_until(WsClient& ws, double timeout_s, const std::function<bool(const json&)>& stop) {
  std::vector<json> out;
  const auto t0 = Clock::now();
  while (since(t0) < timeout_s) {
    const auto m = ws.read(std::max(0.01, timeout_s - since(t0)));
    if (!m) break;
    out.push_back(json::parse(*m));
    if (stop(out.back())) break;
  }
  return out;
}

// Seconds until the subscriber's first frame (-1 if none within timeout_s).
double first_frame_after(WsClient& sub, double timeout_s) {
  const auto t0 = Clock::now();
  const auto msgs = read_until(sub, timeout_s, [](const json& m) { return m["type"] == "frame"; });
  return !msgs.empty() && msgs.back()["type"] == "frame" ? since(t0) : -1;
}

std::size_t count_frames(const std::vector<json>& msgs) {
  std::size_t n = 0;
  for (const auto& m : msgs) n += m["type"] == "frame";
  return n;
}

// SIGTERM, and the time until behaved has exited (its status must be 0). A subscriber, if any,
// reads meanwhile, as a frontend does (else the close handshake waits for http.shutdown_grace_s).
double stop_time(Daemon& d, WsClient* sub = nullptr) {
  std::thread reader;
  if (sub) reader = std::thread([sub] { sub->wait_closed(5); });
  const auto t0 = Clock::now();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(10), 0) << d.log();
  const double t = since(t0);
  if (reader.joinable()) reader.join();
  return t;
}

}  // namespace

class MicCapture : public ::testing::TestWithParam<int> {};

// Real speech played into the virtual device comes out as frames at 30 fps at the configured
// rate, and the mouth moves with it: AU26 (jaw) rises well above its level in silence.
TEST_P(MicCapture, SpeechFromTheVirtualDeviceBecomesFrames) {
  const int rate = GetParam();
  PulseServer pulse(rate);
  const std::uint16_t port = free_port();
  Daemon d(mic_config(port, rate));
  WsClient sub;
  ASSERT_TRUE(sub.connect(port, "/v1/frames?stream=mic")) << sub.error();
  const json hello = json::parse(sub.read(5).value_or("{}"));
  ASSERT_EQ(hello.value("type", ""), "hello") << hello.dump();
  EXPECT_EQ(hello["stream"]["source"], "mic");
  EXPECT_EQ(hello["stream"]["sample_rate"], rate);
  EXPECT_TRUE(hello["stream"]["active"].get<bool>());
  // The device's start-up (PulseAudio's first periods, then D), then 2 s of silence, then speech.
  const double start_s = first_frame_after(sub, 5);
  ASSERT_GE(start_s, 0) << d.log();
  const auto quiet = read_until(sub, 2.0, [](const json&) { return false; });
  pulse.play(kSample);
  (void)read_until(sub, 1.0, [](const json&) { return false; });  // D and the player's start
  const auto speech = read_until(sub, 4.0, [](const json&) { return false; });
  const auto max_jaw = [](const std::vector<json>& msgs) {
    double m = 0;
    for (const auto& f : msgs)
      if (f["type"] == "frame") m = std::max(m, f["au"][15].get<double>());  // AU26_r
    return m;
  };
  EXPECT_GE(count_frames(quiet), 50u);   // 30 fps for 2 s, less the start
  EXPECT_GE(count_frames(speech), 110u);  // 120 in 4 s
  EXPECT_GT(max_jaw(speech), max_jaw(quiet) + 0.5) << "quiet " << max_jaw(quiet) << ", speech " << max_jaw(speech);
  EXPECT_EQ(health(port).value("status", ""), "ok");
  const double t = stop_time(d, &sub);
  EXPECT_LT(t, 1.0) << "SIGTERM while capturing took " << t << " s";
  std::printf("capture at %d Hz: first frame %.2f s after the hello; %zu frames in 2 s of silence, %zu in 4 s of speech; "
              "jaw max %.2f (silence %.2f); SIGTERM %.3f s\n",
              rate, start_s, count_frames(quiet), count_frames(speech), max_jaw(speech), max_jaw(quiet), t);
}

INSTANTIATE_TEST_SUITE_P(Rates, MicCapture, ::testing::Values(16000, 48000));

// The server killed mid-speech: the loss is logged at once, the stream ends (device_lost) with its
// frames, /healthz says degraded with the reason; the server back: frames again within 2 s, and
// /healthz ok.
TEST(MicFaults, DeviceLossIsLoggedReportedAndRecovered) {
  PulseServer pulse(16000);
  pulse.play(kSample);
  const std::uint16_t port = free_port();
  Daemon d(mic_config(port, 16000));
  WsClient sub;
  ASSERT_TRUE(sub.connect(port, "/v1/frames?stream=mic")) << sub.error();
  // The device's own start-up (PulseAudio's first periods and D), then 1 s of steady capture.
  const double startup = first_frame_after(sub, 5);
  ASSERT_GE(startup, 0) << d.log();
  (void)read_until(sub, 1.0, [](const json&) { return false; });
  const auto t_kill = Clock::now();
  pulse.kill();
  const double logged = time_until([&] { return d.log().find("microphone lost") != std::string::npos; }, 3);
  ASSERT_GE(logged, 0) << d.log();
  EXPECT_LT(logged, 0.1) << "the loss was logged " << logged << " s after the server died";
  const auto ended = read_until(sub, 3, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(ended.empty());
  EXPECT_EQ(ended.back()["type"], "end");
  EXPECT_EQ(ended.back()["reason"], "device_lost");
  const double degraded = time_until([&] { return health(port).value("status", "") == "degraded"; }, 2);
  EXPECT_GE(degraded, 0);
  const json h = health(port);
  EXPECT_NE(h.value("reason", "").find("microphone lost"), std::string::npos) << h.dump();
  std::this_thread::sleep_for(std::chrono::seconds(2));  // a longer outage: several failed attempts
  EXPECT_EQ(health(port).value("status", ""), "degraded");
  {  // The libraries' own complaints about the failed attempts (ALSA's pulse plugin, PortAudio)
     // came through the log, as warnings, not around it.
    const std::string log = d.log();
    EXPECT_NE(log.find("[warning] stderr: ALSA lib pulse.c"), std::string::npos) << log;
    std::istringstream lines(log);
    for (std::string l; std::getline(lines, l);)
      EXPECT_TRUE(l.empty() || l.rfind("[", 0) == 0 || l.rfind("behaved: ", 0) == 0) << "a line around the log: " << l;
  }

  pulse.start();  // the server is back (and plays again)
  // The device is back when a capture gets audio from it (the fresh server's own warm-up: no
  // client gets any before, see PulseServer::wait_for_audio); behave has 2 s from there.
  const double warmup = pulse.wait_for_audio(5);
  ASSERT_GE(warmup, 0) << pulse.log();
  const auto t_back = Clock::now();
  const auto again = read_until(sub, 5, [](const json& m) { return m["type"] == "frame"; });
  const double frames_again = since(t_back);
  ASSERT_FALSE(again.empty()) << d.log();
  EXPECT_EQ(again.back()["type"], "frame") << d.log();
  // behave's back-off (at most 0.5 s), the device's opening and first period, D.
  EXPECT_LT(frames_again, 2.0) << "frames came back " << frames_again << " s after the device (start-up "
                               << startup << " s)";
  bool hello2 = false;
  for (const auto& m : again) hello2 = hello2 || (m["type"] == "hello" && m["stream"]["epoch"] == 2);
  EXPECT_TRUE(hello2) << "the new epoch's hello comes first";
  EXPECT_GE(time_until([&] { return health(port).value("status", "") == "ok"; }, 2), 0);
  const double t = stop_time(d, &sub);
  EXPECT_LT(t, 1.0);
  std::printf("device loss: logged after %.3f s; degraded after %.3f s; frames %.3f s after the device gave audio again "
              "(%.3f s after the server was up again; the device's start-up at the beginning: %.3f s); SIGTERM %.3f s (%.1f s "
              "after the kill)\n",
              logged, degraded, frames_again, frames_again + warmup, startup, t, since(t_kill));
}

// A capture that stops without an error (the server frozen with SIGSTOP, as a hung sound server):
// detected within 1 s as a stall, the stream ends (device_lost; the log says stalled), /healthz
// degraded; the server resumed: frames again within 2 s.
TEST(MicFaults, AStalledCaptureIsDetectedAndRecovered) {
  PulseServer pulse(16000);
  pulse.play(kSample);
  const std::uint16_t port = free_port();
  Daemon d(mic_config(port, 16000));
  WsClient sub;
  ASSERT_TRUE(sub.connect(port, "/v1/frames?stream=mic")) << sub.error();
  // The device's own start-up (PulseAudio's first periods and D), then 1 s of steady capture.
  const double startup = first_frame_after(sub, 5);
  ASSERT_GE(startup, 0) << d.log();
  (void)read_until(sub, 1.0, [](const json&) { return false; });
  pulse.freeze(true);
  const double detected = time_until([&] { return d.log().find("capture stalled") != std::string::npos; }, 5);
  ASSERT_GE(detected, 0) << d.log();
  EXPECT_LT(detected, 1.0) << "the stall was detected after " << detected << " s";
  const auto ended = read_until(sub, 3, [](const json& m) { return m["type"] == "end"; });
  ASSERT_FALSE(ended.empty());
  EXPECT_EQ(ended.back()["reason"], "device_lost");  // protocols.md has no other reason; the log says "stalled"
  EXPECT_NE(health(port).value("reason", "").find("stalled"), std::string::npos) << health(port).dump();
  // Still frozen: the reopened device gives no audio, so no empty epochs are opened.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const auto none = read_until(sub, 0.2, [](const json&) { return false; });
  EXPECT_EQ(none.size(), 0u) << none.front().dump();
  pulse.freeze(false);
  const auto t_back = Clock::now();
  const auto again = read_until(sub, 5, [](const json& m) { return m["type"] == "frame"; });
  const double frames_again = since(t_back);
  ASSERT_FALSE(again.empty()) << d.log();
  EXPECT_EQ(again.back()["type"], "frame") << d.log();
  EXPECT_LT(frames_again, 2.0) << "start-up " << startup << " s";  // as for a loss (above)
  EXPECT_GE(time_until([&] { return health(port).value("status", "") == "ok"; }, 2), 0);
  // SIGTERM while stalled again.
  pulse.freeze(true);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double t = stop_time(d, &sub);
  EXPECT_LT(t, 1.0) << "SIGTERM during a stall took " << t << " s";
  std::printf("stall: detected after %.3f s; frames %.3f s after the resume (the device's start-up: %.3f s); SIGTERM "
              "while stalled %.3f s\n",
              detected, frames_again, startup, t);
}

// SIGTERM while the device is gone and the daemon waits to retry: the wait is cut short, and the
// device is not tried again (it used to wait out the back-off, here 10 s, then retry).
TEST(MicFaults, SigtermDuringTheReopenWaitStopsAtOnce) {
  PulseServer pulse(16000);
  const std::uint16_t port = free_port();
  Daemon d(mic_config(port, 16000, 10.0, 10.0));
  WsClient sub;  // the capture running steadily first (a kill during its start-up: see CMakeLists)
  ASSERT_TRUE(sub.connect(port, "/v1/frames?stream=mic")) << sub.error();
  ASSERT_GE(first_frame_after(sub, 5), 0) << d.log();
  pulse.kill();
  ASSERT_GE(time_until([&] { return d.log().find("microphone lost") != std::string::npos; }, 3), 0) << d.log();
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const double t = stop_time(d, &sub);
  EXPECT_LT(t, 1.0) << "SIGTERM during the back-off took " << t << " s";
  EXPECT_EQ(d.log().find("attempt 1"), std::string::npos) << d.log();
  std::printf("SIGTERM during the back-off: %.3f s\n", t);
}
