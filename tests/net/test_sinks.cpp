// Push outputs: UDP frames (protocols.md §3.1), Greta over ZeroMQ (§4.1), VMC over OSC/UDP (§6).
// Real sockets on 127.0.0.1 with ephemeral ports; every receive has a timeout.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <optional>
#include <spdlog/logger.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <sstream>
#include <thread>
#include <zmq.hpp>

#include "behave/core/formats.hpp"
#include "behave/net/greta_asap.hpp"
#include "behave/net/greta_zmq.hpp"
#include "behave/net/udp_frames.hpp"
#include "behave/net/vmc.hpp"
#include "paced_sender.hpp"

using namespace behave;
using namespace behave::net;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

// The §2.2 example frame at full precision (as tests/unit/test_formats.cpp builds it).
std::array<float, core::kNumOutputs> example_values() {
  std::array<float, core::kNumOutputs> v{};
  const float g[6] = {0.100372f, 0.050186f, -0.993683f, 0.080444f, 0.050277f, -0.995490f};
  for (int i = 0; i < 6; ++i) v[i] = g[i];
  const double mx = (g[0] + g[3]) / 2.0, my = (g[1] + g[4]) / 2.0, mz = (g[2] + g[5]) / 2.0;
  v[6] = static_cast<float>(std::atan2(mx, -mz));
  v[7] = static_cast<float>(std::atan2(my, -mz));
  v[8] = 0.0512f;
  v[9] = -0.1187f;
  v[10] = 0.0203f;
  const float aus[17] = {0.5f, 0.3f, 0.0f, 0.2f, 1.2f, 0.4f, 0.0f, 0.1f, 2.1f, 0.3f, 0.0f, 0.2f, 0.0f, 0.0f, 1.5f, 0.8f, 0.0f};
  for (int i = 0; i < 17; ++i) v[11 + i] = aus[i];
  return v;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string f;
  while (std::getline(ss, f, sep)) out.push_back(f);
  return out;
}

// A UDP socket on 127.0.0.1:<ephemeral>.
struct UdpReceiver {
  int fd = -1;
  std::uint16_t port = 0;
  UdpReceiver() {
    fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    socklen_t len = sizeof a;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
  }
  ~UdpReceiver() { ::close(fd); }
  std::string target() const { return "127.0.0.1:" + std::to_string(port); }
  struct Datagram {
    std::vector<std::uint8_t> bytes;
    Clock::time_point at;
    std::string str() const { return {bytes.begin(), bytes.end()}; }
  };
  std::optional<Datagram> recv(std::chrono::milliseconds timeout) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) != 1) return std::nullopt;
    std::vector<std::uint8_t> b(65536);
    const auto n = ::recv(fd, b.data(), b.size(), 0);
    if (n < 0) return std::nullopt;
    b.resize(static_cast<std::size_t>(n));
    return Datagram{std::move(b), Clock::now()};
  }
};

// An io_context running on its own thread.
struct IoThread {
  boost::asio::io_context io;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work{io.get_executor()};
  std::thread t{[this] { io.run(); }};
  ~IoThread() {
    work.reset();
    io.stop();
    t.join();
  }
};

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// UDP frames

TEST(UdpFrames, FrameDatagramIsByteExact) {
  // Hand-written from protocols.md §3.1 + §2.2: "v", "stream", "epoch" right after "type".
  const std::string want =
      "{\"type\":\"frame\",\"v\":1,\"stream\":\"mic\",\"epoch\":1,\"seq\":123,\"t\":4.116667,\"au\":[0.5,0.3,"
      "0.0,0.2,1.2,0.4,0.0,0.1,2.1,0.3,0.0,0.2,0.0,0.0,1.5,0.8,0.0],\"head\":[0.0512,-0.1187,0.0203],"
      "\"gaze\":[0.1004,0.0502,-0.9937,0.0804,0.0503,-0.9955],\"gaze_angle\":[0.0907,0.0505]}";
  EXPECT_EQ(udp_frame_json("mic", 1, {123, example_values()}), want);
  EXPECT_THROW(udp_frame_json("bad id", 1, {0, example_values()}), std::invalid_argument);
  // An agent's frame as the daemon serialised it: its mode (and style) travel in the datagram.
  core::FrameMeta meta;
  meta.mode = "listening";
  const std::string agent = core::frame_json({123, example_values()}, meta);
  EXPECT_EQ(udp_frame_json("mic", 1, {123, example_values()}, &agent), want.substr(0, want.size() - 1) + ",\"mode\":\"listening\"}");
}

TEST(UdpFrames, WorstCaseFrameFitsIn1200Bytes) {
  std::array<float, core::kNumOutputs> v{};
  for (std::size_t i = 0; i < 6; ++i) v[i] = (i % 3 == 2) ? -0.5773503f : -0.5773502f;
  for (std::size_t i = 6; i < 11; ++i) v[i] = -3.1415926f;
  for (std::size_t i = 11; i < core::kNumOutputs; ++i) v[i] = 4.1234f;
  const std::string j = udp_frame_json(std::string(32, 'x'), UINT64_MAX, {UINT64_MAX / 4, v});
  EXPECT_LE(j.size(), 1200u) << j;
}

TEST(UdpFrames, TargetsAreValidatedNamingTheBadEntry) {
  UdpFrameSinkConfig c;
  EXPECT_EQ(validate(c), "");
  c.targets = {"127.0.0.1:8766", "localhost", "[::1]:9"};
  EXPECT_NE(validate(c).find("udp_out.targets[1] = \"localhost\": no port; expected host:port"), std::string::npos)
      << validate(c);
  c.targets = {"127.0.0.1:0"};
  EXPECT_NE(validate(c).find("udp_out.targets[0] = \"127.0.0.1:0\": the port must be 1-65535"), std::string::npos)
      << validate(c);
  c.targets = {"127.0.0.1:70000"};
  EXPECT_NE(validate(c).find("targets[0]"), std::string::npos);
  c.targets = {"::1:9"};
  EXPECT_NE(validate(c).find("brackets"), std::string::npos);
  c.targets = {"[::1]:9", "127.0.0.1:1"};
  EXPECT_EQ(validate(c), "");
  c.targets = {};
  EXPECT_NE(validate(c), "");
  IoThread io;
  c.targets = {"127.0.0.1:5", ":5"};
  try {
    UdpFrameSink s(io.io, c);
    FAIL() << "accepted a bad target";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("udp_out.targets[1] = \":5\""), std::string::npos) << e.what();
  }
}

TEST(UdpFrames, HelloFramesHelloEverySecondAndEndThreeTimes) {
  UdpReceiver rx;
  IoThread io;
  UdpFrameSinkConfig cfg;
  cfg.targets = {rx.target()};
  UdpFrameSink sink(io.io, cfg);

  core::HelloInfo hi;
  hi.model = "aed-mosi-2022@3f2a9c1e";
  hi.latency_s = 0.537;
  const std::string hello = core::hello_json(hi);
  core::EndInfo ei;
  ei.frames = 2;
  ei.duration_s = 0.1;
  const std::string end = core::end_json(ei);

  sink.hello("mic", 1, hello);
  auto h1 = rx.recv(1000ms);
  ASSERT_TRUE(h1);
  EXPECT_EQ(h1->str(), hello);
  EXPECT_LE(h1->bytes.size(), 1200u);

  for (std::uint64_t k = 0; k < 2; ++k) {
    const core::BehaviourFrame f{k, example_values()};
    sink.frame("mic", 1, f);
    auto d = rx.recv(1000ms);
    ASSERT_TRUE(d);
    EXPECT_EQ(d->str(), udp_frame_json("mic", 1, f));
    EXPECT_LE(d->bytes.size(), 360u);
  }

  auto h2 = rx.recv(1500ms);  // the re-sent hello
  ASSERT_TRUE(h2);
  EXPECT_EQ(h2->str(), hello);
  EXPECT_NEAR(ms_between(h1->at, h2->at), 1000, 200);

  sink.end("mic", 1, end);
  std::vector<UdpReceiver::Datagram> ends;
  while (auto d = rx.recv(500ms)) {
    ends.push_back(*d);
    if (ends.size() == 3) break;
  }
  ASSERT_EQ(ends.size(), 3u);
  for (const auto& d : ends) EXPECT_EQ(d.str(), end);
  EXPECT_NEAR(ms_between(ends[0].at, ends[1].at), 50, 30);
  EXPECT_NEAR(ms_between(ends[1].at, ends[2].at), 50, 30);

  // No fourth end and no more hello once the stream ended.
  EXPECT_FALSE(rx.recv(1200ms));
  const auto c = sink.counters();
  EXPECT_EQ(c.sent, 1u + 2u + 1u + 3u);
  EXPECT_EQ(c.failed, 0u);
}

TEST(UdpFrames, OversizeMessagesAreRefusedAndCounted) {
  UdpReceiver rx;
  IoThread io;
  UdpFrameSinkConfig cfg;
  cfg.targets = {rx.target()};
  cfg.max_datagram = 400;
  auto ring = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16);
  ring->set_pattern("%l %v");
  auto log = std::make_shared<spdlog::logger>("net.udp_out", ring);
  UdpFrameSink sink(io.io, cfg, log);
  core::HelloInfo hi;
  hi.model = "m";
  sink.hello("mic", 1, core::hello_json(hi));  // ≈ 700 bytes
  sink.frame("mic", 1, {0, example_values()});
  auto d = rx.recv(1000ms);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->str().rfind("{\"type\":\"frame\"", 0), 0u);
  EXPECT_EQ(sink.counters().oversize, 1u);
  const auto logs = ring->last_formatted();
  ASSERT_EQ(logs.size(), 1u);
  EXPECT_EQ(logs[0].rfind("error udp_out: hello of ", 0), 0u) << logs[0];
  EXPECT_NE(logs[0].find("exceeds max_datagram 400, not sent"), std::string::npos) << logs[0];
}

TEST(UdpFrames, SendErrorsAreCountedNeverThrown) {
  IoThread io;
  UdpFrameSinkConfig cfg;
  cfg.targets = {"255.255.255.255:9"};  // broadcast without SO_BROADCAST: EACCES
  UdpFrameSink sink(io.io, cfg);
  for (int i = 0; i < 3; ++i) EXPECT_NO_THROW(sink.frame("mic", 1, {std::uint64_t(i), example_values()}));
  const auto until = Clock::now() + 1s;
  while (sink.counters().failed < 3 && Clock::now() < until) std::this_thread::sleep_for(5ms);
  EXPECT_EQ(sink.counters().failed, 3u);
  EXPECT_EQ(sink.counters().sent, 0u);
  // Non-finite values and bad stream ids are refused, not thrown.
  auto v = example_values();
  v[3] = std::nanf("");
  EXPECT_NO_THROW(sink.frame("mic", 1, {0, v}));
  EXPECT_NO_THROW(sink.frame("no spaces", 1, {0, example_values()}));
  EXPECT_EQ(sink.counters().refused, 2u);
}

// ------------------------------------------------------------------------------------------------
// Greta ZeroMQ

namespace {

struct Sub {
  zmq::context_t ctx{1};
  zmq::socket_t s{ctx, zmq::socket_type::sub};
  explicit Sub(const std::string& ep) {
    s.set(zmq::sockopt::subscribe, "");
    s.set(zmq::sockopt::linger, 0);
    s.connect(ep);
  }
  struct Msg {
    std::string text;
    Clock::time_point at;
  };
  std::optional<Msg> recv(std::chrono::milliseconds timeout) {
    s.set(zmq::sockopt::rcvtimeo, static_cast<int>(timeout.count()));
    zmq::message_t m;
    if (!s.recv(m)) return std::nullopt;
    EXPECT_FALSE(m.more()) << "single-part strings only";
    return Msg{m.to_string(), Clock::now()};
  }
  // The next message starting with `prefix`, skipping others.
  std::optional<Msg> next(const std::string& prefix, std::chrono::milliseconds timeout = 2000ms) {
    const auto until = Clock::now() + timeout;
    while (Clock::now() < until) {
      auto m = recv(std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now()) + 1ms);
      if (m && m->text.rfind(prefix, 0) == 0) return m;
    }
    return std::nullopt;
  }
};

GretaZmqConfig test_config() {
  GretaZmqConfig c;
  c.endpoint = "tcp://127.0.0.1:*";
  return c;
}

std::uint64_t data_frame(const std::string& line) { return std::stoull(split(line.substr(5), ',').at(0)); }

std::array<float, core::kNumOutputs> varied(int k) {
  auto v = example_values();
  v[11] = 0.25f * static_cast<float>(k);  // AU01
  v[8] = 0.01f * static_cast<float>(k);   // pose_Rx
  return v;
}

}  // namespace

TEST(GretaZmq, HeaderIsByteExactRepeatsEverySecondAndIdleSendsNeutralAt30Fps) {
  GretaZmqPublisher pub(test_config());
  ASSERT_EQ(pub.endpoint().rfind("tcp://127.0.0.1:", 0), 0u) << pub.endpoint();
  Sub sub(pub.endpoint());
  std::vector<Sub::Msg> headers, data;
  bool header_first = false;
  const auto until = Clock::now() + 2300ms;
  while (Clock::now() < until) {
    auto m = sub.recv(200ms);
    if (!m) continue;
    if (headers.empty() && data.empty()) header_first = m->text.rfind("HEADER:", 0) == 0;
    (m->text.rfind("HEADER:", 0) == 0 ? headers : data).push_back(*m);
  }
  EXPECT_TRUE(header_first) << "a subscriber's first message is the HEADER";
  // The first is the subscriber's own (at its connection), then the periodic ones.
  ASSERT_GE(headers.size(), 3u);
  for (const auto& h : headers) EXPECT_EQ(h.text, core::greta_zmq_header());
  for (std::size_t i = 2; i < headers.size(); ++i) EXPECT_NEAR(ms_between(headers[i - 1].at, headers[i].at), 1000, 150);

  // Neutral frames: values neutral, frame numbers consecutive, timestamp (frame − 1)/30, ≈ 30 fps.
  ASSERT_GE(data.size(), 50u);
  EXPECT_LE(data.size(), 80u);
  const auto neutral = core::neutral_values();
  for (std::size_t i = 0; i < data.size(); ++i) {
    const std::uint64_t f = data_frame(data[i].text);
    EXPECT_EQ(data[i].text, core::greta_zmq_data(f, neutral));
    EXPECT_EQ(split(data[i].text, ',').at(2), core::format_fixed(static_cast<double>(f - 1) / 30.0, 3));
    if (i) {
      EXPECT_EQ(f, data_frame(data[i - 1].text) + 1);
    }
  }
  // The rate from the arrival times, after any backlog the test read at once (frames that waited
  // in the subscriber's queue while this thread was still starting, as under a sanitizer).
  std::size_t k0 = 0;
  while (k0 + 1 < data.size() && ms_between(data[k0].at, data[k0 + 1].at) < 5) ++k0;
  ASSERT_GE(data.size() - k0, 40u) << k0 << " of " << data.size() << " frames came in the first burst";
  const double fps = static_cast<double>(data.size() - 1 - k0) * 1000.0 / ms_between(data[k0].at, data.back().at);
  EXPECT_NEAR(fps, 30, 3);
  EXPECT_GT(pub.counters().neutral, 0u);
  EXPECT_EQ(pub.counters().data, 0u);
}

// Greta's reader warns for every DATA line before its first HEADER: a subscriber that connects
// while frames flow (here neutral ones at 30 fps, headers only every 10 s) gets the HEADER first,
// at once, every time; and the subscriptions of subscribers that come and go do not pile up.
TEST(GretaZmq, ALateSubscribersFirstMessageIsTheHeader) {
  auto cfg = test_config();
  cfg.header_interval_s = 10;
  GretaZmqPublisher pub(cfg);
  std::this_thread::sleep_for(300ms);  // DATA flowing before anyone listens
  for (int i = 0; i < 12; ++i) {
    Sub late(pub.endpoint());
    const auto t0 = Clock::now();
    auto first = late.recv(2000ms);
    ASSERT_TRUE(first) << "subscriber " << i << ": nothing within 2 s";
    EXPECT_EQ(first->text, core::greta_zmq_header()) << "subscriber " << i << " got first: " << first->text.substr(0, 40);
    EXPECT_LT(ms_between(t0, first->at), 500) << "subscriber " << i;
    auto second = late.recv(1000ms);
    ASSERT_TRUE(second);
    EXPECT_EQ(second->text.rfind("DATA:", 0), 0u) << second->text.substr(0, 40);
    std::this_thread::sleep_for(std::chrono::milliseconds(37 * (i % 3)));  // connect at varied phases of the 30 fps
  }
  EXPECT_GT(pub.counters().neutral, 12u);
  EXPECT_EQ(pub.counters().send_failed, 0u);
}

TEST(GretaZmq, DataCountsFromOneWithPublisherTimestamps) {
  auto cfg = test_config();
  cfg.idle_after_s = 10;  // no neutral frames in this test
  cfg.header_interval_s = 0.1;
  GretaZmqPublisher pub(cfg);
  Sub sub(pub.endpoint());
  ASSERT_TRUE(sub.next("HEADER:"));  // the subscription is live
  for (int k = 1; k <= 3; ++k) pub.push({static_cast<std::uint64_t>(1000 + k), varied(k)});  // source seq unused
  const char* stamps[] = {"0.000", "0.033", "0.067"};
  for (int k = 1; k <= 3; ++k) {
    auto m = sub.next("DATA:");
    ASSERT_TRUE(m) << "DATA " << k;
    EXPECT_EQ(m->text, core::greta_zmq_data(static_cast<std::uint64_t>(k), varied(k)));
    EXPECT_EQ(data_frame(m->text), static_cast<std::uint64_t>(k));
    EXPECT_EQ(split(m->text, ',').at(2), stamps[k - 1]);
  }
  // The publisher counts a message after zmq has taken it, so the subscriber can see the third
  // before the count says 3 (under ASan it did): wait for it, bounded.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (pub.counters().data < 3u && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  EXPECT_EQ(pub.counters().data, 3u);
  EXPECT_EQ(pub.counters().last_frame, 3u);
}

TEST(GretaZmq, SourceFramesInterruptNeutralWithoutResettingTheCounter) {
  GretaZmqPublisher pub(test_config());
  Sub sub(pub.endpoint());
  auto first = sub.next("DATA:");  // a neutral frame
  ASSERT_TRUE(first);
  // 9 source frames at 30 fps: no neutral frame in between (67 ms not reached).
  Clock::time_point last_push;
  for (int k = 0; k < 9; ++k) {
    if (k) std::this_thread::sleep_for(33ms);
    last_push = Clock::now();
    pub.push({0, varied(k + 1)});
  }
  const auto neutral = core::neutral_values();
  std::vector<Sub::Msg> data;
  const auto until = Clock::now() + 400ms;
  while (Clock::now() < until)
    if (auto m = sub.next("DATA:", 200ms)) data.push_back(*m);
  // Everything from the first frame on, consecutive.
  std::uint64_t prev = data_frame(first->text);
  std::vector<std::pair<bool, Sub::Msg>> tagged;  // (is source, msg)
  for (const auto& m : data) {
    const std::uint64_t f = data_frame(m.text);
    EXPECT_EQ(f, prev + 1) << m.text;
    prev = f;
    tagged.emplace_back(m.text != core::greta_zmq_data(f, neutral), m);
  }
  // The source frames came, in order, contiguously, and neutral frames resumed after them.
  std::size_t first_src = tagged.size(), last_src = 0, n_src = 0;
  for (std::size_t i = 0; i < tagged.size(); ++i)
    if (tagged[i].first) {
      first_src = std::min(first_src, i);
      last_src = i;
      ++n_src;
    }
  ASSERT_EQ(n_src, 9u);
  EXPECT_EQ(last_src - first_src + 1, 9u) << "neutral frames between source frames";
  int k = 1;
  for (std::size_t i = first_src; i <= last_src; ++i, ++k)
    EXPECT_EQ(tagged[i].second.text, core::greta_zmq_data(data_frame(tagged[i].second.text), varied(k)));
  ASSERT_LT(last_src + 1, tagged.size()) << "neutral frames did not resume";
  // Received no earlier than sent: the first neutral frame came ≥ 67 ms after the last push.
  const double gap = ms_between(last_push, tagged[last_src + 1].second.at);
  EXPECT_GE(gap, 60);
  EXPECT_LE(gap, 200);
}

TEST(GretaZmq, OptionsInvertGazeYAndThresholdAuC) {
  auto cfg = test_config();
  const auto v = example_values();
  auto plain = split(greta_data_line(1, v, cfg), ',');
  cfg.invert_gaze_y = true;
  cfg.au_c = GretaAuC::threshold;
  auto opt = split(greta_data_line(1, v, cfg), ',');
  ASSERT_EQ(plain.size(), 53u);
  ASSERT_EQ(opt.size(), 53u);
  for (std::size_t i : {6u, 9u, 12u}) EXPECT_EQ(opt[i], "-" + plain[i]) << i;  // gaze_0_y, gaze_1_y, gaze_angle_y
  for (std::size_t i = 36; i < 53; ++i) EXPECT_EQ(plain[i], "1");
  // AU_c threshold: AU06 (1.2), AU12 (2.1), AU25 (1.5) are ≥ 1.0.
  const std::string want_c = "0,0,0,0,1,0,0,0,1,0,0,0,0,0,1,0,0";
  std::string got_c;
  for (std::size_t i = 36; i < 53; ++i) got_c += (i > 36 ? "," : "") + opt[i];
  EXPECT_EQ(got_c, want_c);
  // A non-finite frame is counted and skipped; the counter does not advance.
  cfg = test_config();
  cfg.idle_after_s = 10;
  GretaZmqPublisher pub(cfg);
  auto bad = example_values();
  bad[0] = std::nanf("");
  pub.push({0, bad});
  pub.push({0, v});
  const auto until = Clock::now() + 1s;
  while (pub.counters().data < 1 && Clock::now() < until) std::this_thread::sleep_for(2ms);
  EXPECT_EQ(pub.counters().bad_frames, 1u);
  EXPECT_EQ(pub.counters().last_frame, 1u);
}

TEST(GretaZmq, BindFailureNamesTheEndpointAndPushNeverBlocks) {
  GretaZmqPublisher a(test_config());
  auto cfg = test_config();
  cfg.endpoint = a.endpoint();
  try {
    GretaZmqPublisher b(cfg);
    FAIL() << "second bind succeeded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("greta.zmq.endpoint = \"" + a.endpoint() + "\""), std::string::npos)
        << e.what();
  }
  cfg.endpoint = "nonsense";
  EXPECT_THROW(GretaZmqPublisher c(cfg), std::invalid_argument);

  const auto t0 = Clock::now();
  for (int i = 0; i < 20000; ++i) a.push({0, example_values()});
  EXPECT_LT(ms_between(t0, Clock::now()), 1000);
  const auto until = Clock::now() + 2s;
  auto done = [&] { const auto c = a.counters(); return c.data + c.queue_dropped == 20000u; };
  while (!done() && Clock::now() < until) std::this_thread::sleep_for(5ms);
  EXPECT_TRUE(done());
  a.stop();
  a.stop();  // idempotent
}

// ------------------------------------------------------------------------------------------------
// VMC / OSC

namespace {

// A minimal OSC decoder: messages and (non-nested) bundles, tags i, f, s.
struct OscReader {
  const std::uint8_t* p;
  std::size_t n, pos = 0;
  bool ok = true;
  std::uint32_t u32() {
    if (pos + 4 > n) return ok = false, 0;
    const std::uint32_t v = (std::uint32_t(p[pos]) << 24) | (std::uint32_t(p[pos + 1]) << 16) |
                            (std::uint32_t(p[pos + 2]) << 8) | p[pos + 3];
    pos += 4;
    return v;
  }
  std::string str() {
    std::size_t e = pos;
    while (e < n && p[e]) ++e;
    if (e >= n) return ok = false, std::string();
    std::string s(reinterpret_cast<const char*>(p + pos), e - pos);
    const std::size_t padded = (s.size() / 4 + 1) * 4;
    for (std::size_t i = pos + s.size(); i < pos + padded; ++i)
      if (i >= n || p[i] != 0) ok = false;
    pos += padded;
    return s;
  }
};

std::optional<OscMessage> decode_message(const std::uint8_t* p, std::size_t n) {
  OscReader r{p, n};
  OscMessage m;
  m.address = r.str();
  const std::string tags = r.str();
  if (!r.ok || tags.empty() || tags[0] != ',') return std::nullopt;
  for (char t : tags.substr(1)) {
    if (t == 'i') m.args.emplace_back(static_cast<std::int32_t>(r.u32()));
    else if (t == 'f') m.args.emplace_back(std::bit_cast<float>(r.u32()));
    else if (t == 's') m.args.emplace_back(r.str());
    else return std::nullopt;
  }
  if (!r.ok || r.pos != n) return std::nullopt;
  return m;
}

// Messages of a datagram; `timetag` set for a bundle. Empty on a malformed datagram.
std::vector<OscMessage> decode_packet(const std::vector<std::uint8_t>& d, std::uint64_t* timetag = nullptr,
                                      bool* is_bundle = nullptr) {
  std::vector<OscMessage> out;
  if (d.size() >= 16 && std::memcmp(d.data(), "#bundle\0", 8) == 0) {
    if (is_bundle) *is_bundle = true;
    OscReader r{d.data(), d.size(), 8};
    const std::uint64_t hi = r.u32(), lo = r.u32();
    if (timetag) *timetag = (hi << 32) | lo;
    while (r.ok && r.pos < d.size()) {
      const std::uint32_t size = r.u32();
      if (!r.ok || r.pos + size > d.size() || size % 4) return {};
      auto m = decode_message(d.data() + r.pos, size);
      if (!m) return {};
      out.push_back(*m);
      r.pos += size;
    }
    return out;
  }
  if (is_bundle) *is_bundle = false;
  if (auto m = decode_message(d.data(), d.size())) out.push_back(*m);
  return out;
}

std::string shape_of(const OscMessage& m) { return std::get<std::string>(m.args.at(0)); }
float f_arg(const OscMessage& m, std::size_t i) { return std::get<float>(m.args.at(i)); }

}  // namespace

TEST(VmcOsc, BlendValJawOpenIsExactly36Bytes) {
  const auto b = encode_osc({"/VMC/Ext/Blend/Val", {std::string("jawOpen"), 0.16f}});
  std::vector<std::uint8_t> want;
  for (char c : std::string("/VMC/Ext/Blend/Val")) want.push_back(static_cast<std::uint8_t>(c));
  want.insert(want.end(), {0, 0});  // 18 chars + NUL, padded to 20
  want.insert(want.end(), {',', 's', 'f', 0});
  for (char c : std::string("jawOpen")) want.push_back(static_cast<std::uint8_t>(c));
  want.push_back(0);
  want.insert(want.end(), {0x3E, 0x23, 0xD7, 0x0A});  // 0.16f big-endian
  ASSERT_EQ(b.size(), 36u);
  EXPECT_EQ(b, want);
}

TEST(VmcOsc, MessageAndBundleLayout) {
  const auto ok = encode_osc({"/VMC/Ext/OK", {std::int32_t{1}}});
  const std::vector<std::uint8_t> want_ok = {'/', 'V', 'M', 'C', '/', 'E', 'x', 't', '/', 'O', 'K', 0,
                                             ',', 'i', 0,   0,   0,   0,   0,   1};
  EXPECT_EQ(ok, want_ok);
  const auto apply = encode_osc({"/VMC/Ext/Blend/Apply", {}});
  EXPECT_EQ(apply.size(), 24u + 4u);  // 20 chars + NUL → 24, "," + NUL → 4
  const auto b = encode_osc_bundle({ok, apply});
  ASSERT_EQ(b.size(), 16u + 4 + ok.size() + 4 + apply.size());
  EXPECT_EQ(std::memcmp(b.data(), "#bundle\0\0\0\0\0\0\0\0\1\0\0\0\x14", 20), 0);
  std::uint64_t tt = 0;
  const auto msgs = decode_packet(b, &tt);
  EXPECT_EQ(tt, 1u);
  ASSERT_EQ(msgs.size(), 2u);
  EXPECT_EQ(msgs[1].address, "/VMC/Ext/Blend/Apply");
  // Strings whose length is a multiple of 4 still get a full word of NULs.
  EXPECT_EQ(encode_osc({"/abc", {}}).size(), 8u + 4u);
}

TEST(VmcRotation, HeadQuaternionWorkedExample) {
  const auto q = head_quaternion(0.0512, -0.1187, 0.0203);
  EXPECT_NEAR(q.x, 0.0249, 5e-5);
  EXPECT_NEAR(q.y, -0.0596, 5e-5);
  EXPECT_NEAR(q.z, 0.0086, 5e-5);
  EXPECT_NEAR(q.w, 0.9979, 5e-5);
  for (double a : {-3.1, -1.0, 0.0, 0.7, 3.1})
    for (double b : {-2.0, 0.3})
      for (double c : {-3.14159, 1.5}) {
        const auto r = head_quaternion(a, b, c);
        EXPECT_NEAR(r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w, 1.0, 1e-12);
        EXPECT_GE(r.w, 0.0);
      }
  const auto id = head_quaternion(0, 0, 0);
  EXPECT_EQ(id.w, 1.0);
  EXPECT_EQ(id.x, 0.0);
}

TEST(VmcRotation, EyesAreHeadRelativeAndClamped) {
  // Looking at the camera with the head still: identity.
  auto e = eye_rotation({0, 0, -1}, 0, 0, 0);
  EXPECT_DOUBLE_EQ(e.yaw, 0);
  EXPECT_DOUBLE_EQ(e.pitch, 0);
  EXPECT_DOUBLE_EQ(e.q.w, 1);
  // Looking where the face points, whatever the head rotation: identity (e = Rᵀd = (0,0,1)).
  const double rx = 0.2, ry = -0.3, rz = 0.1;
  const double ca = std::cos(rx), sa = std::sin(rx), cb = std::cos(ry), sb = std::sin(ry), cc = std::cos(rz),
               sc = std::sin(rz);
  // g = R·(0,0,−1) = −(third column of Rx·Ry·Rz)
  const std::array<double, 3> g = {-sb, sa * cb, -ca * cb};
  (void)cc;
  (void)sc;
  e = eye_rotation(g, rx, ry, rz);
  EXPECT_NEAR(e.yaw, 0, 1e-12);
  EXPECT_NEAR(e.pitch, 0, 1e-12);
  // Towards image-left (the face's own right) → yaw > 0; down (image y > 0) → pitch > 0.
  e = eye_rotation({-0.3, 0.2, -0.9}, 0, 0, 0);
  EXPECT_NEAR(e.yaw, std::atan2(0.3, 0.9), 1e-12);
  EXPECT_NEAR(e.pitch, std::atan2(-(-0.2), std::hypot(0.3, 0.9)), 1e-12);
  // q = qy(θ) ⊗ qx(φ)
  const double hy = e.yaw / 2, hp = e.pitch / 2;
  EXPECT_NEAR(e.q.x, std::cos(hy) * std::sin(hp), 1e-12);
  EXPECT_NEAR(e.q.y, std::sin(hy) * std::cos(hp), 1e-12);
  EXPECT_NEAR(e.q.z, -std::sin(hy) * std::sin(hp), 1e-12);
  EXPECT_NEAR(e.q.w, std::cos(hy) * std::cos(hp), 1e-12);
  // Clamps ±0.5 yaw, ±0.4 pitch.
  e = eye_rotation({-1, 0, -0.1}, 0, 0, 0);
  EXPECT_DOUBLE_EQ(e.yaw, 0.5);
  e = eye_rotation({1, 0, -0.1}, 0, 0, 0);
  EXPECT_DOUBLE_EQ(e.yaw, -0.5);
  e = eye_rotation({0, -1, -0.1}, 0, 0, 0);
  EXPECT_DOUBLE_EQ(e.pitch, -0.4);
  e = eye_rotation({0, 1, -0.1}, 0, 0, 0);
  EXPECT_DOUBLE_EQ(e.pitch, 0.4);
}

TEST(VmcMapping, FullFrameBundlesParseBackToTheExpectedMessages) {
  VmcConfig cfg;
  const auto v = example_values();
  const auto msgs = vmc_messages(v, 4.1, cfg);
  const auto dgs = vmc_datagrams(msgs, cfg);
  ASSERT_EQ(dgs.size(), 2u);  // ≈ 1.9 KB split at 1400
  std::vector<OscMessage> back;
  for (std::size_t i = 0; i < dgs.size(); ++i) {
    EXPECT_LE(dgs[i].size(), 1400u);
    std::uint64_t tt = 0;
    bool bundle = false;
    const auto part = decode_packet(dgs[i], &tt, &bundle);
    ASSERT_FALSE(part.empty()) << "datagram " << i << " does not parse";
    EXPECT_TRUE(bundle);
    EXPECT_EQ(tt, 1u);
    for (const auto& m : part) {
      EXPECT_TRUE(m.address != "/VMC/Ext/T" || i == 0) << "T in a later bundle";
      EXPECT_TRUE(m.address != "/VMC/Ext/Blend/Apply" || i + 1 == dgs.size()) << "Apply not in the last";
    }
    back.insert(back.end(), part.begin(), part.end());
  }
  EXPECT_EQ(back, msgs);

  // The expected content, message by message.
  ASSERT_EQ(back.size(), 2u + 3u + 32u + 1u);
  EXPECT_EQ(back[0], (OscMessage{"/VMC/Ext/OK", {std::int32_t{1}}}));
  EXPECT_EQ(back[1], (OscMessage{"/VMC/Ext/T", {4.1f}}));
  const char* bones[] = {"Head", "LeftEye", "RightEye"};
  const float pos[3][3] = {{0, 0.09f, 0}, {-0.03f, 0.07f, 0.05f}, {0.03f, 0.07f, 0.05f}};
  for (int b = 0; b < 3; ++b) {
    const auto& m = back[2 + b];
    EXPECT_EQ(m.address, "/VMC/Ext/Bone/Pos");
    ASSERT_EQ(m.args.size(), 8u);
    EXPECT_EQ(shape_of(m), bones[b]);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(f_arg(m, 1 + k), pos[b][k]);
    const double n2 = std::pow(f_arg(m, 4), 2) + std::pow(f_arg(m, 5), 2) + std::pow(f_arg(m, 6), 2) + std::pow(f_arg(m, 7), 2);
    EXPECT_NEAR(n2, 1.0, 1e-6);
  }
  EXPECT_NEAR(f_arg(back[2], 4), 0.0249, 5e-5);
  EXPECT_NEAR(f_arg(back[2], 5), -0.0596, 5e-5);
  EXPECT_NEAR(f_arg(back[2], 6), 0.0086, 5e-5);
  EXPECT_NEAR(f_arg(back[2], 7), 0.9979, 5e-5);
  const char* names[] = {"browInnerUp", "browOuterUpLeft", "browOuterUpRight", "browDownLeft", "browDownRight",
                         "eyeWideLeft", "eyeWideRight", "cheekSquintLeft", "cheekSquintRight", "eyeSquintLeft",
                         "eyeSquintRight", "noseSneerLeft", "noseSneerRight", "mouthUpperUpLeft", "mouthUpperUpRight",
                         "mouthSmileLeft", "mouthSmileRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft",
                         "mouthFrownRight", "mouthShrugLower", "mouthShrugUpper", "mouthStretchLeft",
                         "mouthStretchRight", "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft",
                         "mouthLowerDownRight", "jawOpen", "eyeBlinkLeft", "eyeBlinkRight"};
  // AU_r of the example: AU01 .5 AU02 .3 AU04 0 AU05 .2 AU06 1.2 AU07 .4 AU09 0 AU10 .1 AU12 2.1 AU14 .3
  // AU15 0 AU17 .2 AU20 0 AU23 0 AU25 1.5 AU26 .8 AU45 0
  const double w[] = {0.1,  0.06, 0.06, 0,    0,    0.04, 0.04, 0.24, 0.24, 0.08, 0.08,
                      0,    0,    0.02, 0.02, 0.42, 0.42, 0.06, 0.06, 0,    0,    0.04,
                      0.012, 0,   0,    0,    0,    0.09, 0.09, 0.16, 0,    0};
  for (int i = 0; i < 32; ++i) {
    const auto& m = back[5 + i];
    EXPECT_EQ(m.address, "/VMC/Ext/Blend/Val");
    EXPECT_EQ(shape_of(m), names[i]);
    EXPECT_NEAR(f_arg(m, 1), w[i], 1e-6) << names[i];
  }
  EXPECT_EQ(f_arg(back[5 + 29], 1), 0.16f);  // jawOpen = 0.8/5, as float
  EXPECT_EQ(back.back(), (OscMessage{"/VMC/Ext/Blend/Apply", {}}));

  // Smaller datagrams: more bundles, same messages, Apply still last, T still only in the first.
  cfg.max_datagram = 512;
  const auto small = vmc_datagrams(msgs, cfg);
  EXPECT_GE(small.size(), 4u);
  back.clear();
  for (const auto& d : small) {
    EXPECT_LE(d.size(), 512u);
    const auto part = decode_packet(d);
    back.insert(back.end(), part.begin(), part.end());
  }
  EXPECT_EQ(back, msgs);
  EXPECT_EQ(decode_packet(small.back()).back().address, "/VMC/Ext/Blend/Apply");
}

TEST(VmcMapping, BundleFalseSendsBareMessages) {
  VmcConfig cfg;
  cfg.bundle = false;
  const auto msgs = vmc_messages(example_values(), 0, cfg);
  const auto dgs = vmc_datagrams(msgs, cfg);
  ASSERT_EQ(dgs.size(), msgs.size());
  for (std::size_t i = 0; i < dgs.size(); ++i) {
    bool bundle = true;
    const auto m = decode_packet(dgs[i], nullptr, &bundle);
    EXPECT_FALSE(bundle);
    ASSERT_EQ(m.size(), 1u);
    EXPECT_EQ(m[0], msgs[i]);
  }
}

TEST(VmcMapping, EyeBlendshapesVrm0PresetsAndGains) {
  auto v = core::neutral_values();
  // Both eyes towards the face's own right (image-left) and down.
  for (int e = 0; e < 2; ++e) {
    v[3 * e + 0] = -0.3f;
    v[3 * e + 1] = 0.1f;
    v[3 * e + 2] = -0.9f;
  }
  VmcConfig cfg;
  cfg.eyes = VmcEyes::both;
  auto msgs = vmc_messages(v, 0, cfg);
  std::map<std::string, float> shapes;
  int eye_bones = 0;
  for (const auto& m : msgs) {
    if (m.address == "/VMC/Ext/Blend/Val") shapes[shape_of(m)] = f_arg(m, 1);
    if (m.address == "/VMC/Ext/Bone/Pos" && shape_of(m) != "Head") ++eye_bones;
  }
  EXPECT_EQ(eye_bones, 2);
  EXPECT_EQ(shapes.size(), 32u + 8u);
  const double n = std::sqrt(0.09 + 0.01 + 0.81);
  const double yaw = std::atan2(0.3 / n, 0.9 / n), pitch = std::atan2(0.1 / n, std::hypot(0.3 / n, 0.9 / n));
  EXPECT_NEAR(shapes["eyeLookOutRight"], yaw / 0.5, 1e-5);
  EXPECT_NEAR(shapes["eyeLookInLeft"], yaw / 0.5, 1e-5);
  EXPECT_EQ(shapes["eyeLookInRight"], 0.0f);
  EXPECT_EQ(shapes["eyeLookOutLeft"], 0.0f);
  EXPECT_NEAR(shapes["eyeLookDownLeft"], pitch / 0.4, 1e-5);
  EXPECT_NEAR(shapes["eyeLookDownRight"], pitch / 0.4, 1e-5);
  EXPECT_EQ(shapes["eyeLookUpLeft"], 0.0f);

  // blendshapes only: no eye bones.
  cfg.eyes = VmcEyes::blendshapes;
  eye_bones = 0;
  for (const auto& m : vmc_messages(v, 0, cfg))
    if (m.address == "/VMC/Ext/Bone/Pos" && shape_of(m) != "Head") ++eye_bones;
  EXPECT_EQ(eye_bones, 0);

  // VRM 0.x presets.
  cfg.blendshape_set = VmcBlendshapeSet::vrm0;
  v[11 + 16] = 3.0f;  // AU45 3 = closed
  v[11 + 15] = 2.5f;  // AU26
  shapes.clear();
  for (const auto& m : vmc_messages(v, 0, cfg))
    if (m.address == "/VMC/Ext/Blend/Val") shapes[shape_of(m)] = f_arg(m, 1);
  EXPECT_EQ(shapes.size(), 5u + 4u);
  EXPECT_NEAR(shapes["Blink"], std::min(1.0, 1.67 * 3 / 5), 1e-6);
  EXPECT_NEAR(shapes["A"], 0.5, 1e-6);
  EXPECT_EQ(shapes["Joy"], 0.0f);
  EXPECT_NEAR(shapes["LookRight"], yaw / 0.5, 1e-5);
  EXPECT_EQ(shapes["LookLeft"], 0.0f);
  EXPECT_NEAR(shapes["LookDown"], pitch / 0.4, 1e-5);

  // Custom gains; a shape named twice gets the larger weight, once.
  cfg = {};
  cfg.au_map = {{"AU26", "jawOpen", 2.0}, {"AU12", "jawOpen", 1.0}, {"AU45", "eyeBlinkLeft", 1.67}};
  shapes.clear();
  int n_jaw = 0;
  for (const auto& m : vmc_messages(v, 0, cfg))
    if (m.address == "/VMC/Ext/Blend/Val") {
      shapes[shape_of(m)] = f_arg(m, 1);
      n_jaw += shape_of(m) == "jawOpen";
    }
  EXPECT_EQ(n_jaw, 1);
  EXPECT_EQ(shapes.size(), 2u);
  EXPECT_EQ(shapes["jawOpen"], 1.0f);  // clamp(2·2.5/5)
  // Non-finite values are refused.
  v[9] = std::nanf("");
  EXPECT_THROW(vmc_messages(v, 0, cfg), std::invalid_argument);
}

TEST(VmcMapping, ConfigErrorsNameTheKey) {
  VmcConfig c;
  EXPECT_EQ(validate(c), "");
  c.au_map = {{"AU01", "browInnerUp", 1}, {"AU28", "x", 1}};
  EXPECT_NE(validate(c).find("vmc.au_map[1].au = \"AU28\""), std::string::npos) << validate(c);
  c.au_map = {{"AU01", "brow inner", 1}};
  EXPECT_NE(validate(c).find("vmc.au_map[0].shape"), std::string::npos);
  c.au_map = {{"AU01", "b", -1}};
  EXPECT_NE(validate(c).find("vmc.au_map[0].gain"), std::string::npos);
  c = {};
  c.max_datagram = 100;
  EXPECT_NE(validate(c).find("vmc.max_datagram = 100"), std::string::npos);
  c = {};
  c.target = "nowhere";
  EXPECT_NE(validate(c).find("vmc.target = \"nowhere\""), std::string::npos);
  c = {};
  c.head_pos[1] = std::nanf("");
  EXPECT_NE(validate(c).find("vmc.bone_pos.Head"), std::string::npos);
  EXPECT_THROW(VmcSink s(c), std::invalid_argument);
}

TEST(VmcSink, NeutralWhileIdleThenTheFrameOnOneOutputClock) {
  UdpReceiver rx;
  VmcConfig cfg;
  cfg.target = rx.target();
  VmcSink sink(cfg);
  // Neutral frames: identity head, zero shapes, T = n/30.
  std::vector<float> ts;
  auto collect = [&](std::chrono::milliseconds dur, bool stop_on_jaw) {
    std::optional<float> jaw;
    const auto until = Clock::now() + dur;
    while (Clock::now() < until) {
      auto d = rx.recv(100ms);
      if (!d) continue;
      const auto msgs = decode_packet(d->bytes);
      EXPECT_FALSE(msgs.empty());
      for (const auto& m : msgs) {
        if (m.address == "/VMC/Ext/T") ts.push_back(f_arg(m, 0));
        if (m.address == "/VMC/Ext/Blend/Val" && shape_of(m) == "jawOpen" && f_arg(m, 1) != 0.0f) jaw = f_arg(m, 1);
      }
      if (stop_on_jaw && jaw) return jaw;
    }
    return jaw;
  };
  EXPECT_FALSE(collect(300ms, false));
  ASSERT_GE(ts.size(), 5u);
  sink.push({0, example_values()});
  const auto jaw = collect(1000ms, true);
  ASSERT_TRUE(jaw);
  EXPECT_EQ(*jaw, 0.16f);
  for (std::size_t i = 0; i < ts.size(); ++i) EXPECT_FLOAT_EQ(ts[i], static_cast<float>(static_cast<double>(i) / 30.0)) << i;
  sink.stop();
  const auto c = sink.counters();
  EXPECT_EQ(c.frames, 1u);
  EXPECT_GE(c.neutral, 5u);
  EXPECT_EQ(c.send_failed, 0u);
  EXPECT_EQ(c.datagrams, 2 * (c.frames + c.neutral));
}

// The thread both Greta and VMC send from (net/src/paced_sender.hpp). While the send function is
// busy, a full queue drops its oldest frames, counted; frames then go out in order; no neutral
// frame is sent while frames keep coming, and neutral frames resume after idle_after_s.
TEST(PacedSender, FullQueueDropsTheOldestThenSendsInOrderAndIdlesToNeutral) {
  std::mutex m;
  std::condition_variable cv;
  bool release = false;
  std::vector<std::pair<float, bool>> sent;  // (values[0], neutral)
  PacedSender::Config cfg;
  cfg.queue_frames = 3;
  cfg.idle_after_s = 0.3;
  cfg.neutral_period_s = 0.05;
  PacedSender ps(cfg, [&](const PacedSender::Values& v, bool neutral) {
    std::unique_lock lk(m);
    sent.emplace_back(v[0], neutral);
    cv.notify_all();
    cv.wait(lk, [&] { return release; });  // the first call holds the thread until released
  });
  auto frame = [](float x) {
    PacedSender::Values v{};
    v[0] = x;
    return v;
  };
  ps.push(frame(0));
  {
    std::unique_lock lk(m);
    ASSERT_TRUE(cv.wait_for(lk, std::chrono::seconds(5), [&] { return !sent.empty(); }));
  }
  for (int k = 1; k <= 6; ++k) ps.push(frame(float(k)));  // the queue keeps 4, 5, 6
  EXPECT_EQ(ps.dropped(), 3u);
  {
    std::lock_guard lk(m);
    release = true;
  }
  cv.notify_all();
  // 0, 4, 5, 6, then neutral frames once 0.3 s passed without a frame.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  for (;;) {
    {
      std::lock_guard lk(m);
      if (sent.size() >= 6) break;
    }
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "neutral frames did not come";
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ps.stop();
  ps.push(frame(9));  // ignored after stop
  std::lock_guard lk(m);
  ASSERT_GE(sent.size(), 6u);
  const float expected[] = {0, 4, 5, 6};
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(sent[std::size_t(i)].first, expected[i]) << i;
    EXPECT_FALSE(sent[std::size_t(i)].second) << i;
  }
  for (std::size_t i = 4; i < sent.size(); ++i) EXPECT_TRUE(sent[i].second) << i;
  EXPECT_EQ(ps.dropped(), 3u);
}

// The periodic task runs at its period: never more often than due, and on a loaded machine at
// least most of the times due.
TEST(PacedSender, TaskRunsAtItsPeriod) {
  std::atomic<int> tasks{0};
  PacedSender::Config cfg;
  cfg.idle_after_s = 10;  // no neutral frames in this test
  cfg.task_period_s = 0.1;
  PacedSender ps(cfg, [](const PacedSender::Values&, bool) {}, [&] { ++tasks; });
  std::this_thread::sleep_for(std::chrono::milliseconds(550));
  ps.stop();
  const int n = tasks.load();
  EXPECT_GE(n, 3);  // 5 due in 0.55 s; a loaded machine (sanitizers, parallel tests) runs some late
  EXPECT_LE(n, 5);  // never more than were due
}

// ---- Greta ASAP / MODIFF lines (protocols.md §4.3) -----------------------------------------------

namespace {

// Greta's side: a TCP server on loopback that takes one client at a time and collects its lines.
class LineServer {
 public:
  explicit LineServer(std::uint16_t port = 0) {  // 0: an ephemeral port
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << std::strerror(errno);
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    ::listen(fd_, 1);
  }
  ~LineServer() {
    drop_client();
    ::close(fd_);
  }
  LineServer(const LineServer&) = delete;
  LineServer& operator=(const LineServer&) = delete;
  std::uint16_t port() const { return port_; }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  // Accepts the client (within timeout) and reads complete lines until `n` arrived or the deadline.
  std::vector<std::string> lines(std::size_t n, std::chrono::milliseconds timeout) {
    const auto until = Clock::now() + timeout;
    std::vector<std::string> out;
    while (out.size() < n && Clock::now() < until) {
      if (client_ < 0) {
        pollfd p{fd_, POLLIN, 0};
        if (::poll(&p, 1, 50) == 1) client_ = ::accept(fd_, nullptr, nullptr);
        continue;
      }
      pollfd p{client_, POLLIN, 0};
      if (::poll(&p, 1, 50) != 1) continue;
      char b[4096];
      const ssize_t k = ::recv(client_, b, sizeof b, 0);
      if (k <= 0) break;
      buf_.append(b, static_cast<std::size_t>(k));
      for (std::size_t nl; (nl = buf_.find('\n')) != std::string::npos; buf_.erase(0, nl + 1)) out.push_back(buf_.substr(0, nl));
    }
    return out;
  }
  void drop_client() {
    if (client_ >= 0) ::close(client_);
    client_ = -1;
    buf_.clear();
  }

 private:
  int fd_ = -1, client_ = -1;
  std::uint16_t port_ = 0;
  std::string buf_;
};

std::vector<std::string> fields_of(const std::string& line) {
  std::vector<std::string> f;
  std::stringstream ss(line);
  for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
  return f;
}

}  // namespace

TEST(GretaAsap, OneGreta25FpsRowPerLineWithTimestampZero) {
  LineServer greta;
  GretaAsapConfig c;
  c.connect = greta.target();
  GretaAsapClient client(c);
  // 2 s of frames at 30 fps, pose_Rx rising: 49 rows at 25 fps centre times (0.020 … 1.980),
  // each the §4.2 row with its timestamp replaced by 0.000.
  std::vector<core::BehaviourFrame> frames;
  for (std::uint64_t k = 0; k < 60; ++k) {
    auto v = core::neutral_values();
    v[8] = 0.01f * static_cast<float>(k);
    frames.push_back({k, v});
  }
  std::ostringstream csv;
  core::write_greta_csv(csv, frames);
  std::vector<std::string> want;
  std::stringstream rows(csv.str());
  std::string line;
  std::getline(rows, line);  // header
  while (std::getline(rows, line)) want.push_back("0.000" + line.substr(line.find(',')));
  // Push once connected (lines queued before the connection are stale and dropped).
  const auto deadline = Clock::now() + 5s;
  while (!client.counters().connected && Clock::now() < deadline) {
    greta.lines(0, 20ms);
    std::this_thread::sleep_for(5ms);
  }
  ASSERT_TRUE(client.counters().connected);
  for (const auto& f : frames) client.push(f);
  const auto got = greta.lines(want.size(), 5000ms);
  ASSERT_EQ(got.size(), want.size());
  EXPECT_EQ(got, want);
  for (const auto& l : got) ASSERT_EQ(fields_of(l).size(), 32u) << l;
  // The counter is raised after send() returns, which can be after Greta has read the line.
  const auto counted = Clock::now() + 2s;
  while (client.counters().lines < want.size() && Clock::now() < counted) std::this_thread::sleep_for(1ms);
  EXPECT_EQ(client.counters().lines, want.size());
}

TEST(GretaAsap, ConnectsWhenGretaComesUpAndReconnectsAfterALoss) {
  std::uint16_t port = 0;
  {
    LineServer probe;  // a free port, then closed: nothing listens there yet
    port = probe.port();
  }
  GretaAsapConfig c;
  c.connect = "127.0.0.1:" + std::to_string(port);
  c.retry_s = 0.2;
  GretaAsapClient client(c);
  std::this_thread::sleep_for(300ms);
  EXPECT_FALSE(client.counters().connected);
  EXPECT_EQ(client.counters().connects, 0u);
  LineServer greta(port);  // Greta starts
  auto push_until_lines = [&](LineServer& server, std::uint64_t& seq) {
    std::vector<std::string> got;
    const auto until = Clock::now() + 5s;
    while (got.empty() && Clock::now() < until) {
      for (int i = 0; i < 6; ++i) client.push({seq++, core::neutral_values()});
      got = server.lines(1, 100ms);
    }
    return got;
  };
  std::uint64_t seq = 0;
  EXPECT_FALSE(push_until_lines(greta, seq).empty()) << "never connected";
  EXPECT_EQ(client.counters().connects, 1u);
  greta.drop_client();  // Greta restarts its reader: the connection is lost
  EXPECT_FALSE(push_until_lines(greta, seq).empty()) << "did not reconnect";
  EXPECT_EQ(client.counters().connects, 2u);
  client.stop();
}

TEST(GretaAsap, ConfigErrorsNameTheKey) {
  GretaAsapConfig c;
  EXPECT_EQ(validate(c), "");
  c.connect = "nowhere";
  EXPECT_NE(validate(c).find("greta.asap.connect = \"nowhere\""), std::string::npos) << validate(c);
  c = {};
  c.retry_s = 0;
  EXPECT_NE(validate(c).find("greta.asap.retry_s"), std::string::npos) << validate(c);
  EXPECT_THROW(GretaAsapClient client(c), std::invalid_argument);
  EXPECT_EQ(asap_line("0.020,1,2"), "0.000,1,2\n");
}
