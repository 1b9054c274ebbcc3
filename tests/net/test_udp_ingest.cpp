// UDP audio ingest (protocols.md §3.2): real loopback sockets through UdpIngest, plus the
// socket-free UdpIngestEngine with injected time where timing must be exact.
// Every wait has a timeout, so a bug fails the test instead of hanging it.
#include "behave/net/udp_ingest.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>

#include <fstream>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>
#include <vector>

using namespace behave::net;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

struct Event {
  std::string kind;  // start / end
  std::string stream;
  std::uint64_t epoch = 0;
  std::uint32_t rate = 0;
  std::string reason;
  std::size_t samples_before = 0;  // audio delivered to that stream before the event
};

// Collects callbacks (called on the io thread) for the test thread.
struct Recorder {
  std::mutex m;
  std::condition_variable cv;
  std::vector<Event> events;
  std::map<std::string, std::vector<float>> audio;

  UdpIngestCallbacks callbacks() {
    UdpIngestCallbacks cb;
    cb.on_start = [this](const std::string& s, std::uint64_t e, std::uint32_t r) {
      std::lock_guard lk(m);
      events.push_back({"start", s, e, r, "", audio[s].size()});
      cv.notify_all();
    };
    cb.on_audio = [this](const std::string& s, const float* p, std::size_t n) {
      std::lock_guard lk(m);
      audio[s].insert(audio[s].end(), p, p + n);
      cv.notify_all();
    };
    cb.on_end = [this](const std::string& s, const std::string& reason) {
      std::lock_guard lk(m);
      events.push_back({"end", s, 0, 0, reason, audio[s].size()});
      cv.notify_all();
    };
    return cb;
  }
  template <class Pred>
  bool wait(Pred p, std::chrono::milliseconds timeout = 2000ms) {
    std::unique_lock lk(m);
    return cv.wait_for(lk, timeout, [&] { return p(); });
  }
  bool wait_samples(const std::string& s, std::size_t n) {
    return wait([&] { return audio[s].size() >= n; });
  }
  bool wait_events(std::size_t n) {
    return wait([&] { return events.size() >= n; });
  }
  std::vector<float> samples(const std::string& s) {
    std::lock_guard lk(m);
    return audio[s];
  }
  std::vector<Event> evs() {
    std::lock_guard lk(m);
    return events;
  }
};

// A UdpIngest on 127.0.0.1:<ephemeral> with its io_context on a thread, and a sender socket.
struct Harness {
  boost::asio::io_context io;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work{io.get_executor()};
  Recorder rec;
  std::unique_ptr<UdpIngest> ingest;
  std::thread thread;
  int fd = -1;
  sockaddr_in to{};

  explicit Harness(UdpIngestConfig cfg = {}) {
    cfg.bind = "127.0.0.1:0";
    ingest = std::make_unique<UdpIngest>(io, cfg, rec.callbacks());
    thread = std::thread([this] { io.run(); });
    fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    to.sin_family = AF_INET;
    to.sin_port = htons(ingest->port());
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  }
  ~Harness() {
    ingest->stop();  // closes the socket and cancels the timer: run() then runs out of work
    work.reset();
    thread.join();
    ::close(fd);
  }
  void send(const std::vector<std::uint8_t>& d) {
    ASSERT_EQ(::sendto(fd, d.data(), d.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to),
              static_cast<ssize_t>(d.size()));
  }
  std::uint64_t total_counted() {
    const auto st = ingest->stats();
    std::uint64_t t = 0;
    for (auto c : st.packets) t += c;
    return t;
  }
  bool wait_counted(std::uint64_t n, std::chrono::milliseconds timeout = 2000ms) {
    const auto until = Clock::now() + timeout;
    while (total_counted() < n) {
      if (Clock::now() > until) return false;
      std::this_thread::sleep_for(2ms);
    }
    return true;
  }
};

constexpr std::size_t kN = 160;  // samples per packet (10 ms at 16 kHz)

std::int16_t sample_value(std::uint64_t i) { return static_cast<std::int16_t>((i * 37) % 20000 - 10000); }

// s16 mono packet k of stream `id`: samples k·160 … with sample_value(i).
std::vector<std::uint8_t> s16_packet(std::uint32_t id, std::uint32_t seq, std::uint64_t first, std::uint8_t flags = 0,
                                     std::size_t n = kN, std::uint32_t rate = 16000) {
  UdpAudioHeader h;
  h.stream_id = id;
  h.seq = seq;
  h.first_sample = first;
  h.flags = flags;
  h.sample_rate = rate;
  h.sample_count = static_cast<std::uint16_t>(n);
  std::vector<std::uint8_t> pcm(2 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto q = static_cast<std::uint16_t>(sample_value(first + i));
    pcm[2 * i] = static_cast<std::uint8_t>(q);
    pcm[2 * i + 1] = static_cast<std::uint8_t>(q >> 8);
  }
  return encode_udp_audio(h, pcm.data(), pcm.size());
}
std::vector<std::uint8_t> pkt(std::uint32_t id, std::uint32_t k, std::uint8_t flags = 0) {
  return s16_packet(id, k, std::uint64_t(k) * kN, flags);
}
std::vector<std::uint8_t> end_only(std::uint32_t id, std::uint32_t seq, std::uint64_t first) {
  return s16_packet(id, seq, first, kUdpFlagEnd, 0);
}

float expected(std::uint64_t i) { return static_cast<float>(sample_value(i)) / 32767.0f; }

void expect_samples(const std::vector<float>& got, std::uint64_t from, std::uint64_t to, std::size_t offset = 0) {
  for (std::uint64_t i = from; i < to; ++i) {
    ASSERT_LT(offset + (i - from), got.size());
    ASSERT_EQ(got[offset + (i - from)], expected(i)) << "sample " << i;
  }
}

}  // namespace

TEST(UdpIngestSocket, InOrderPacketsGiveExactSamplesAndEndStops) {
  Harness h;
  h.send(pkt(7, 0, kUdpFlagStart));
  for (std::uint32_t k = 1; k < 5; ++k) h.send(pkt(7, k));
  h.send(end_only(7, 5, 5 * kN));
  ASSERT_TRUE(h.rec.wait_events(2));
  const auto ev = h.rec.evs();
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].kind, "start");
  EXPECT_EQ(ev[0].stream, "udp-7");
  EXPECT_EQ(ev[0].epoch, 1u);
  EXPECT_EQ(ev[0].rate, 16000u);
  EXPECT_EQ(ev[1].kind, "end");
  EXPECT_EQ(ev[1].reason, "stop");
  const auto a = h.rec.samples("udp-7");
  ASSERT_EQ(a.size(), 5 * kN);
  expect_samples(a, 0, 5 * kN);
  const auto st = h.ingest->stats();
  EXPECT_EQ(st[UdpIngestResult::ok], 6u);
  EXPECT_EQ(st.concealed_samples, 0u);
  EXPECT_EQ(st.open_streams, 0u);
}

TEST(UdpIngestSocket, ReorderedWithinJitterComeOutInOrder) {
  Harness h;
  for (std::uint32_t k : {0u, 2u, 1u, 4u, 3u}) h.send(pkt(3, k, k == 0 ? kUdpFlagStart : 0));
  ASSERT_TRUE(h.rec.wait_samples("udp-3", 5 * kN));
  const auto a = h.rec.samples("udp-3");
  ASSERT_EQ(a.size(), 5 * kN);
  expect_samples(a, 0, 5 * kN);
  EXPECT_EQ(h.ingest->stats().concealed_samples, 0u);
}

TEST(UdpIngestSocket, MissingPacketBecomesExactlyThatManyZeros) {
  Harness h;
  for (std::uint32_t k : {0u, 1u, 3u, 4u}) h.send(pkt(3, k, k == 0 ? kUdpFlagStart : 0));
  ASSERT_TRUE(h.rec.wait_samples("udp-3", 5 * kN));
  const auto a = h.rec.samples("udp-3");
  ASSERT_EQ(a.size(), 5 * kN);
  expect_samples(a, 0, 2 * kN);
  for (std::size_t i = 2 * kN; i < 3 * kN; ++i) ASSERT_EQ(a[i], 0.0f) << i;
  expect_samples(a, 3 * kN, 5 * kN, 3 * kN);
  EXPECT_EQ(h.ingest->stats().concealed_samples, kN);
}

TEST(UdpIngestSocket, DuplicateAndLatePacketsAreDroppedAndCounted) {
  Harness h;
  h.send(pkt(9, 0, kUdpFlagStart));
  h.send(pkt(9, 1));
  h.send(pkt(9, 1));  // duplicate
  h.send(pkt(9, 3));  // 2 is missing …
  ASSERT_TRUE(h.rec.wait_samples("udp-9", 4 * kN));  // … and concealed after the jitter delay
  h.send(pkt(9, 2));  // late now
  h.send(pkt(9, 0));  // duplicate (seq already seen)
  ASSERT_TRUE(h.wait_counted(6));
  const auto st = h.ingest->stats();
  EXPECT_EQ(st[UdpIngestResult::ok], 3u);
  EXPECT_EQ(st[UdpIngestResult::duplicate], 2u);
  EXPECT_EQ(st[UdpIngestResult::late], 1u);
  const auto a = h.rec.samples("udp-9");
  ASSERT_EQ(a.size(), 4 * kN);
  for (std::size_t i = 2 * kN; i < 3 * kN; ++i) ASSERT_EQ(a[i], 0.0f);
}

TEST(UdpIngestSocket, JumpOverMaxGapEndsWithGapAndStartsANewEpochAtThatPacket) {
  Harness h;
  h.send(pkt(5, 0, kUdpFlagStart));
  h.send(pkt(5, 1));
  ASSERT_TRUE(h.rec.wait_samples("udp-5", 2 * kN));
  const std::uint64_t far = 2 * kN + 16000 + 1;  // more than max_gap_s (1 s) beyond sample 320
  h.send(s16_packet(5, 2, far));
  ASSERT_TRUE(h.rec.wait_events(3));
  ASSERT_TRUE(h.rec.wait_samples("udp-5", 3 * kN));
  const auto ev = h.rec.evs();
  EXPECT_EQ(ev[1].kind, "end");
  EXPECT_EQ(ev[1].reason, "gap");
  EXPECT_EQ(ev[1].samples_before, 2 * kN);
  EXPECT_EQ(ev[2].kind, "start");
  EXPECT_EQ(ev[2].epoch, 2u);
  const auto a = h.rec.samples("udp-5");
  ASSERT_EQ(a.size(), 3 * kN);  // no silence for the jump: the new epoch starts at that packet
  expect_samples(a, far, far + kN, 2 * kN);
}

TEST(UdpIngestSocket, StartOnAnOpenStreamStartsANewEpoch) {
  Harness h;
  h.send(pkt(5, 0, kUdpFlagStart));
  h.send(pkt(5, 1));
  ASSERT_TRUE(h.rec.wait_samples("udp-5", 2 * kN));
  h.send(pkt(5, 0, kUdpFlagStart));  // sender restarted: seq 0, first_sample 0 again
  h.send(pkt(5, 1));
  ASSERT_TRUE(h.rec.wait_samples("udp-5", 4 * kN));
  const auto ev = h.rec.evs();
  ASSERT_EQ(ev.size(), 3u);
  EXPECT_EQ(ev[1].kind, "end");
  EXPECT_EQ(ev[1].reason, "stop");
  EXPECT_EQ(ev[2].kind, "start");
  EXPECT_EQ(ev[2].epoch, 2u);
  EXPECT_EQ(ev[2].samples_before, 2 * kN);
  const auto a = h.rec.samples("udp-5");
  expect_samples(a, 0, 2 * kN, 2 * kN);
}

TEST(UdpIngestSocket, IdleEndsTheStreamAndAnEndedIdRestartsWithTheNextEpoch) {
  UdpIngestConfig cfg;
  cfg.idle_s = 0.2;
  Harness h(cfg);
  h.send(pkt(4, 0, kUdpFlagStart));
  ASSERT_TRUE(h.rec.wait_events(2));
  auto ev = h.rec.evs();
  EXPECT_EQ(ev[1].kind, "end");
  EXPECT_EQ(ev[1].reason, "idle");
  h.send(pkt(4, 0, kUdpFlagStart));
  ASSERT_TRUE(h.rec.wait_events(3));
  ev = h.rec.evs();
  EXPECT_EQ(ev[2].kind, "start");
  EXPECT_EQ(ev[2].epoch, 2u);
}

TEST(UdpIngestSocket, EndWaitsForAReorderedLastPacket) {
  Harness h;
  h.send(pkt(6, 0, kUdpFlagStart));
  h.send(end_only(6, 2, 2 * kN));  // END overtakes packet 1
  h.send(pkt(6, 1));
  ASSERT_TRUE(h.rec.wait_events(2));
  const auto ev = h.rec.evs();
  EXPECT_EQ(ev[1].reason, "stop");
  const auto a = h.rec.samples("udp-6");
  ASSERT_EQ(a.size(), 2 * kN);
  expect_samples(a, 0, 2 * kN);
}

TEST(UdpIngestSocket, EndConcealsAMissingLastPacketThenStops) {
  Harness h;
  h.send(pkt(6, 0, kUdpFlagStart));
  h.send(end_only(6, 2, 2 * kN));  // packet 1 lost
  ASSERT_TRUE(h.rec.wait_events(2));
  const auto a = h.rec.samples("udp-6");
  ASSERT_EQ(a.size(), 2 * kN);
  for (std::size_t i = kN; i < 2 * kN; ++i) ASSERT_EQ(a[i], 0.0f);
  EXPECT_EQ(h.rec.evs()[1].reason, "stop");
  // A straggler after END is late, not a new stream.
  h.send(pkt(6, 1));
  ASSERT_TRUE(h.wait_counted(3));
  EXPECT_EQ(h.ingest->stats()[UdpIngestResult::late], 1u);
  EXPECT_EQ(h.rec.evs().size(), 2u);
}

TEST(UdpIngestSocket, UnknownStreamOpensWithoutStartWithSilenceFromZero) {
  Harness h;
  h.send(pkt(11, 2));  // no START, first_sample 320 (within max_gap_s)
  ASSERT_TRUE(h.rec.wait_samples("udp-11", 3 * kN));
  auto a = h.rec.samples("udp-11");
  ASSERT_EQ(a.size(), 3 * kN);
  for (std::size_t i = 0; i < 2 * kN; ++i) ASSERT_EQ(a[i], 0.0f);
  expect_samples(a, 2 * kN, 3 * kN, 2 * kN);
  // Joined later than max_gap_s: the stream begins at its first packet.
  const std::uint64_t late_join = 5 * 16000;
  h.send(s16_packet(12, 500, late_join));
  ASSERT_TRUE(h.rec.wait_samples("udp-12", kN));
  a = h.rec.samples("udp-12");
  ASSERT_EQ(a.size(), kN);
  expect_samples(a, late_join, late_join + kN);
}

TEST(UdpIngestSocket, ChangedParametersMidStreamAreDroppedAndCounted) {
  Harness h;
  h.send(pkt(2, 0, kUdpFlagStart));
  h.send(s16_packet(2, 1, kN, 0, kN, 8000));  // sample_rate changed without START
  h.send(pkt(2, 2));
  ASSERT_TRUE(h.rec.wait_samples("udp-2", 3 * kN));  // packet 1 concealed like loss
  const auto a = h.rec.samples("udp-2");
  for (std::size_t i = kN; i < 2 * kN; ++i) ASSERT_EQ(a[i], 0.0f);
  EXPECT_EQ(h.ingest->stats()[UdpIngestResult::changed_params], 1u);
}

TEST(UdpIngestSocket, TwoChannelS16AndF32AreAveraged) {
  Harness h;
  constexpr std::size_t n = 64;
  UdpAudioHeader hs;
  hs.stream_id = 20;
  hs.flags = kUdpFlagStart;
  hs.channels = 2;
  hs.sample_rate = 48000;
  hs.sample_count = n;
  std::vector<std::uint8_t> pcm(n * 2 * 2);
  std::vector<float> want_s16(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto l = static_cast<std::int16_t>(1000 * i - 30000), r = static_cast<std::int16_t>(32767 - 77 * i);
    std::memcpy(&pcm[4 * i], &l, 2);  // the test host is little-endian, like the wire
    std::memcpy(&pcm[4 * i + 2], &r, 2);
    want_s16[i] = static_cast<float>((double(static_cast<float>(l) / 32767.0f) + double(static_cast<float>(r) / 32767.0f)) / 2);
  }
  h.send(encode_udp_audio(hs, pcm.data(), pcm.size()));

  UdpAudioHeader hf = hs;
  hf.stream_id = 21;
  hf.format = PcmFormat::f32le;
  std::vector<std::uint8_t> f32(n * 2 * 4);
  std::vector<float> want_f32(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float l = 0.01f * static_cast<float>(i) - 0.3f, r = -0.7f + 0.002f * static_cast<float>(i);
    std::memcpy(&f32[8 * i], &l, 4);
    std::memcpy(&f32[8 * i + 4], &r, 4);
    want_f32[i] = static_cast<float>((double(l) + double(r)) / 2);
  }
  h.send(encode_udp_audio(hf, f32.data(), f32.size()));

  ASSERT_TRUE(h.rec.wait_samples("udp-20", n));
  ASSERT_TRUE(h.rec.wait_samples("udp-21", n));
  EXPECT_EQ(h.rec.samples("udp-20"), want_s16);
  EXPECT_EQ(h.rec.samples("udp-21"), want_f32);

  // A non-finite f32 sample drops the packet.
  hf.flags = 0;
  hf.seq = 1;
  hf.first_sample = n;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&f32[8 * 3 + 4], &nan, 4);
  h.send(encode_udp_audio(hf, f32.data(), f32.size()));
  ASSERT_TRUE(h.wait_counted(3));
  EXPECT_EQ(h.ingest->stats()[UdpIngestResult::nonfinite], 1u);
  EXPECT_EQ(h.rec.samples("udp-21").size(), n);
}

TEST(UdpIngestSocket, EveryInvalidHeaderIsCountedByReason) {
  Harness h;
  const auto good = pkt(1, 0, kUdpFlagStart);
  auto with = [&](std::size_t off, std::uint8_t v) {
    auto d = good;
    d[off] = v;
    return d;
  };
  std::vector<std::pair<std::vector<std::uint8_t>, UdpIngestResult>> cases = {
      {std::vector<std::uint8_t>(good.begin(), good.begin() + 31), UdpIngestResult::bad_length},
      {std::vector<std::uint8_t>(good.begin(), good.end() - 1), UdpIngestResult::bad_length},
      {with(0, 'X'), UdpIngestResult::bad_magic},
      {with(4, 2), UdpIngestResult::bad_version},
      {with(5, 3), UdpIngestResult::bad_format},
      {with(6, 0), UdpIngestResult::bad_channels},
      {with(6, 9), UdpIngestResult::bad_channels},
      {with(7, 4), UdpIngestResult::bad_flags},
      {with(8, 0), UdpIngestResult::bad_stream_id},  // stream_id 1 → 0
      {with(17, 0), UdpIngestResult::bad_rate},      // 16000 → 128 Hz
      {with(22, 1), UdpIngestResult::bad_reserved},
      {s16_packet(1, 0, 0, 0, 0), UdpIngestResult::bad_length},  // sample_count 0 without END
      {s16_packet(1, 0, std::uint64_t(1) << 62, kUdpFlagStart), UdpIngestResult::bad_first_sample},
      {std::vector<std::uint8_t>(), UdpIngestResult::bad_length},
  };
  std::map<UdpIngestResult, std::uint64_t> want;
  for (const auto& [d, r] : cases) {
    if (d.empty()) continue;  // an empty datagram is valid UDP but tested in the engine below
    h.send(d);
    ++want[r];
  }
  ASSERT_TRUE(h.wait_counted(cases.size() - 1));
  const auto st = h.ingest->stats();
  for (const auto& [r, n] : want) EXPECT_EQ(st[r], n) << result_name(r);
  EXPECT_EQ(st[UdpIngestResult::ok], 0u);
  EXPECT_TRUE(h.rec.evs().empty());

  std::set<std::string_view> names;
  for (std::size_t i = 0; i < kNumUdpIngestResults; ++i) names.insert(result_name(static_cast<UdpIngestResult>(i)));
  EXPECT_EQ(names.size(), kNumUdpIngestResults);
  EXPECT_EQ(names.count(""), 0u);

  // The same through the engine, one by one.
  Recorder rec;
  UdpIngestEngine eng(UdpIngestConfig{}, rec.callbacks());
  for (const auto& [d, r] : cases) EXPECT_EQ(eng.on_datagram(d.data(), d.size(), Clock::now()), r) << result_name(r);
}

TEST(UdpIngestSocket, TooManyStreamsAreDroppedAndCounted) {
  UdpIngestConfig cfg;
  cfg.max_streams = 2;
  Harness h(cfg);
  for (std::uint32_t id : {1u, 2u, 3u}) h.send(pkt(id, 0, kUdpFlagStart));
  ASSERT_TRUE(h.wait_counted(3));
  EXPECT_EQ(h.ingest->stats()[UdpIngestResult::too_many_streams], 1u);
  EXPECT_EQ(h.ingest->stats().open_streams, 2u);
}

TEST(UdpIngestSocket, StopEndsOpenStreamsWithShutdown) {
  Harness h;
  h.send(pkt(8, 0, kUdpFlagStart));
  ASSERT_TRUE(h.rec.wait_samples("udp-8", kN));
  h.ingest->stop();
  ASSERT_TRUE(h.rec.wait_events(2));
  EXPECT_EQ(h.rec.evs()[1].reason, "shutdown");
}

// The receive buffer holds udp_in.jitter_ms (at least 100 ms) of every stream's 20 ms datagrams:
// 150 streams' 100 ms sent while nothing reads all arrive; with the buffer sized for one stream
// the kernel drops most of the same burst, and kernel_drops() counts every one.
std::size_t burst_drops_and_ok(std::size_t max_streams, std::uint64_t& drops, std::size_t& wanted, std::size_t& got) {
  UdpIngestConfig cfg;
  cfg.bind = "127.0.0.1:0";
  cfg.max_streams = max_streams;
  cfg.jitter_ms = 40;
  boost::asio::io_context io;  // not run during the burst: nobody reads the socket
  Recorder rec;
  UdpIngest in(io, cfg, rec.callbacks());
  wanted = in.receive_buffer_wanted();
  got = in.receive_buffer_bytes();
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(in.port());
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  constexpr std::uint32_t kStreams = 150, kPerStream = 5;  // 5 x 20 ms = 100 ms each
  for (std::uint32_t k = 0; k < kPerStream; ++k)
    for (std::uint32_t id = 1; id <= kStreams; ++id) {
      const auto d = s16_packet(id, k, std::uint64_t(k) * 320, 0, 320);
      EXPECT_EQ(::sendto(fd, d.data(), d.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to),
                static_cast<ssize_t>(d.size()));
    }
  ::close(fd);
  drops = in.kernel_drops();
  const auto until = Clock::now() + 3s;
  std::uint64_t counted = 0;
  while (Clock::now() < until && counted + drops < kStreams * kPerStream) {
    io.run_for(20ms);
    counted = 0;
    for (auto c : in.stats().packets) counted += c;
  }
  in.stop();
  io.run_for(50ms);
  EXPECT_EQ(counted + drops, kStreams * kPerStream) << "every datagram is either read or counted dropped";
  return static_cast<std::size_t>(counted);
}

TEST(UdpIngestSocket, TheReceiveBufferHoldsTheJitterOfEveryStream) {
  std::uint64_t drops = 0;
  std::size_t wanted = 0, got = 0;
  // 150 streams x 50 datagrams/s x 2 KiB x 100 ms.
  const std::size_t ok = burst_drops_and_ok(150, drops, wanted, got);
  EXPECT_EQ(wanted, 150u * 50u * 2048u / 10u);
  long rmem_max = 0;
  std::ifstream("/proc/sys/net/core/rmem_max") >> rmem_max;
  if (::geteuid() != 0 && static_cast<std::size_t>(rmem_max) < wanted)
    GTEST_SKIP() << "not root and net.core.rmem_max " << rmem_max << " < " << wanted << ": the buffer cannot be had here";
  EXPECT_GE(got + 4096, wanted);
  EXPECT_EQ(drops, 0u);
  EXPECT_EQ(ok, 750u);
  // Sized for one stream (the kernel's default 208 KiB): the same burst overflows it.
  const std::size_t ok1 = burst_drops_and_ok(1, drops, wanted, got);
  EXPECT_EQ(wanted, 212992u);
  EXPECT_GT(drops, 0u);
  EXPECT_LT(ok1, 750u);
}

TEST(UdpIngestSocket, ThousandRandomDatagramsNeverCrash) {
  Harness h;
  std::mt19937 rng(1234);
  const auto good = pkt(1, 0, kUdpFlagStart);
  for (int i = 0; i < 1000; ++i) {
    std::vector<std::uint8_t> d;
    if (i % 2) {
      d.resize(rng() % 700);
      for (auto& b : d) b = static_cast<std::uint8_t>(rng());
    } else {
      d = good;
      for (int k = 0; k < 3; ++k) d[rng() % 32] = static_cast<std::uint8_t>(rng());
    }
    if (d.empty()) d.push_back(0);
    h.send(d);
    if (i % 100 == 99) std::this_thread::sleep_for(5ms);  // keep within the receive buffer
  }
  h.wait_counted(1000, 3000ms);
  EXPECT_LE(h.total_counted(), 1000u);
  EXPECT_GT(h.total_counted(), 900u);
  EXPECT_LE(h.ingest->stats().open_streams, 8u);
}

// ---- the engine, with injected time ----

TEST(UdpIngestEngine, AHoleIsConcealedExactlyWhenTheJitterDelayHasPassed) {
  Recorder rec;
  UdpIngestEngine eng(UdpIngestConfig{}, rec.callbacks());
  const auto t0 = Clock::now();
  auto send = [&](const std::vector<std::uint8_t>& d, Clock::time_point t) {
    return eng.on_datagram(d.data(), d.size(), t);
  };
  EXPECT_EQ(send(pkt(1, 0, kUdpFlagStart), t0), UdpIngestResult::ok);
  EXPECT_EQ(send(pkt(1, 2), t0 + 5ms), UdpIngestResult::ok);
  EXPECT_EQ(rec.samples("udp-1").size(), kN);
  EXPECT_EQ(eng.next_deadline(), t0 + 5ms + 40ms);
  eng.service(t0 + 44ms);
  EXPECT_EQ(rec.samples("udp-1").size(), kN);
  eng.service(t0 + 45ms);
  const auto a = rec.samples("udp-1");
  ASSERT_EQ(a.size(), 3 * kN);
  for (std::size_t i = kN; i < 2 * kN; ++i) ASSERT_EQ(a[i], 0.0f);
  expect_samples(a, 2 * kN, 3 * kN, 2 * kN);
  // Idle after idle_s (2 s) since the last accepted packet.
  EXPECT_EQ(eng.next_deadline(), t0 + 5ms + 2s);
  eng.service(t0 + 5ms + 2s);
  ASSERT_EQ(rec.evs().size(), 2u);
  EXPECT_EQ(rec.evs()[1].reason, "idle");
  EXPECT_EQ(eng.next_deadline(), Clock::time_point::max());
}

TEST(UdpIngestEngine, OverlappingDataIsADuplicateAndPartlyDeliveredDataIsTrimmed) {
  Recorder rec;
  UdpIngestEngine eng(UdpIngestConfig{}, rec.callbacks());
  const auto t0 = Clock::now();
  auto d0 = pkt(1, 0, kUdpFlagStart);
  ASSERT_EQ(eng.on_datagram(d0.data(), d0.size(), t0), UdpIngestResult::ok);
  auto d2 = pkt(1, 2);
  ASSERT_EQ(eng.on_datagram(d2.data(), d2.size(), t0), UdpIngestResult::ok);
  auto overlap = s16_packet(1, 9, 2 * kN + 10);  // overlaps buffered packet 2
  EXPECT_EQ(eng.on_datagram(overlap.data(), overlap.size(), t0), UdpIngestResult::duplicate);
  // A packet straddling `next` (160): only its new part is delivered.
  auto straddle = s16_packet(1, 10, kN - 20, 0, kN + 20);
  EXPECT_EQ(eng.on_datagram(straddle.data(), straddle.size(), t0), UdpIngestResult::ok);
  const auto a = rec.samples("udp-1");
  ASSERT_EQ(a.size(), 3 * kN);
  expect_samples(a, 0, 3 * kN);
}

TEST(UdpIngestEngine, ARepeatedStartDatagramIsADuplicateARestartIsANewEpoch) {
  Recorder rec;
  UdpIngestEngine eng(UdpIngestConfig{}, rec.callbacks());
  const auto t0 = Clock::now();
  const auto start = pkt(1, 0, kUdpFlagStart);
  EXPECT_EQ(eng.on_datagram(start.data(), start.size(), t0), UdpIngestResult::ok);
  EXPECT_EQ(eng.on_datagram(start.data(), start.size(), t0 + 1ms), UdpIngestResult::duplicate);
  const auto p1 = pkt(1, 1);
  EXPECT_EQ(eng.on_datagram(p1.data(), p1.size(), t0 + 2ms), UdpIngestResult::ok);
  // The same START bytes after the epoch moved on: the sender restarted.
  EXPECT_EQ(eng.on_datagram(start.data(), start.size(), t0 + 3ms), UdpIngestResult::ok);
  EXPECT_EQ(eng.on_datagram(p1.data(), p1.size(), t0 + 4ms), UdpIngestResult::ok);
  const auto ev = rec.evs();
  ASSERT_EQ(ev.size(), 3u);
  EXPECT_EQ(ev[1].reason, "stop");
  EXPECT_EQ(ev[2].epoch, 2u);
  EXPECT_EQ(rec.samples("udp-1").size(), 4 * kN);
  EXPECT_EQ(eng.stats()[UdpIngestResult::duplicate], 1u);
}

TEST(UdpIngestEngine, RandomDatagramsAreEachCountedOnce) {
  Recorder rec;
  UdpIngestEngine eng(UdpIngestConfig{}, rec.callbacks());
  std::mt19937 rng(99);
  auto t = Clock::now();
  for (int i = 0; i < 1000; ++i) {
    UdpAudioHeader h;
    h.stream_id = 1 + rng() % 12;
    h.seq = rng() % 64;
    h.flags = static_cast<std::uint8_t>(rng() % 4);
    h.sample_rate = (rng() % 8) ? 16000 : 8000;
    h.channels = static_cast<std::uint8_t>(1 + rng() % 2);
    h.format = (rng() % 4) ? PcmFormat::s16le : PcmFormat::f32le;
    h.sample_count = static_cast<std::uint16_t>(rng() % 200);
    h.first_sample = (rng() % 10) ? (rng() % 40) * 100 : rng();
    std::vector<std::uint8_t> pay(h.payload_bytes());
    for (auto& b : pay) b = static_cast<std::uint8_t>(rng());
    auto d = encode_udp_audio(h, pay.data(), pay.size());
    if (rng() % 5 == 0) d[rng() % d.size()] = static_cast<std::uint8_t>(rng());
    if (rng() % 7 == 0) d.resize(rng() % (d.size() + 1));
    t += std::chrono::milliseconds(rng() % 30);
    eng.on_datagram(d.data(), d.size(), t);
    if (i % 10 == 0) eng.service(t);
  }
  eng.end_all("shutdown");
  const auto st = eng.stats();
  std::uint64_t total = 0;
  for (auto c : st.packets) total += c;
  EXPECT_EQ(total, 1000u);
  EXPECT_EQ(st.open_streams, 0u);
  for (const auto& [name, a] : rec.audio)
    for (float x : a) ASSERT_TRUE(std::isfinite(x)) << name;
  // Starts and ends pair up per stream.
  std::map<std::string, int> open;
  for (const auto& e : rec.events) {
    if (e.kind == "start") EXPECT_EQ(open[e.stream]++, 0) << e.stream;
    else EXPECT_EQ(--open[e.stream], 0) << e.stream;
  }
}

TEST(UdpIngestConfig, BadValuesAreNamed) {
  UdpIngestConfig c;
  EXPECT_EQ(validate(c), "");
  c.bind = "localhost:8767";
  EXPECT_NE(validate(c).find("udp_in.bind = \"localhost:8767\""), std::string::npos);
  c = {};
  c.bind = "127.0.0.1:99999";
  EXPECT_NE(validate(c).find("udp_in.bind"), std::string::npos);
  c = {};
  c.jitter_ms = -1;
  EXPECT_NE(validate(c).find("udp_in.jitter_ms"), std::string::npos);
  c = {};
  c.max_streams = 0;
  EXPECT_NE(validate(c).find("udp_in.max_streams"), std::string::npos);
  c = {};
  c.idle_s = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(validate(c).find("udp_in.idle_s"), std::string::npos);
}

TEST(UdpIngestSocket, BindFailureNamesTheKey) {
  boost::asio::io_context io;
  UdpIngestConfig c;
  c.bind = "127.0.0.1:0";
  UdpIngest a(io, c, {});
  c.bind = "127.0.0.1:" + std::to_string(a.port());
  try {
    UdpIngest b(io, c, {});
    FAIL() << "second bind succeeded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("udp_in.bind"), std::string::npos) << e.what();
  }
}
