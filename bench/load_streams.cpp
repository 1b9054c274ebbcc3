// Load driver for a running behaved (issue 6's benchmarks): N concurrent UDP audio ingest
// streams, each paced in real time from the sample speech, each with a WebSocket subscriber on
// /v1/frames?stream=udp-<k>. Reports, per run: frames received against the frames expected,
// the audio→frame latency (frame k's arrival − the wall time its last audio sample, (k+1)/30 s,
// was sent) p50/p99, audio the daemon dropped (/metrics), and the daemon's RSS.
//
// Usage: load_streams HTTP_PORT UDP_PORT DAEMON_PID STREAMS SECONDS
#include <signal.h>

#include <utility>

#include <algorithm>
#include <utility>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio.hpp>
#include <nlohmann/json.hpp>

#include "behave/features/audio.hpp"
#include "behave/net/udp_audio.hpp"
#include "ws_client.hpp"

using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

double rss_mb(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string l; std::getline(in, l);)
    if (l.rfind("VmRSS:", 0) == 0) return std::stod(l.substr(6)) / 1024.0;
  return 0;
}

double metric(const std::string& text, const std::string& name) {
  double sum = 0;
  std::size_t pos = 0;
  while ((pos = text.find("\n" + name, pos)) != std::string::npos) {
    const auto sp = text.find(' ', pos + 1);
    const auto nl = text.find('\n', sp);
    sum += std::stod(text.substr(sp + 1, nl - sp - 1));
    pos = nl;
  }
  return sum;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 6) {
    std::fprintf(stderr, "usage: %s HTTP_PORT UDP_PORT DAEMON_PID STREAMS SECONDS\n", argv[0]);
    return 2;
  }
  const auto http = static_cast<std::uint16_t>(std::stoi(argv[1]));
  const auto udp = static_cast<std::uint16_t>(std::stoi(argv[2]));
  const int pid = std::stoi(argv[3]);
  const int n = std::stoi(argv[4]);
  const double seconds = std::stod(argv[5]);
  const auto speech = behave::features::load_audio(BEHAVE_SAMPLE_WAV);
  const double rss_before = rss_mb(pid);

  // Subscribers first, so no frame is missed.
  std::vector<std::unique_ptr<behave::test::WsClient>> subs;
  for (int k = 0; k < n; ++k) {
    subs.push_back(std::make_unique<behave::test::WsClient>());
    if (!subs.back()->connect(http, "/v1/frames?stream=udp-" + std::to_string(k + 1))) {
      std::fprintf(stderr, "subscriber %d: %s\n", k, subs.back()->error().c_str());
      return 1;
    }
    (void)subs.back()->read(5);  // the inactive hello
  }
  std::atomic<bool> done{false};
  const auto t0 = Clock::now() + std::chrono::milliseconds(200);
  std::mutex mu;
  std::vector<double> latencies;
  std::vector<std::size_t> frames(static_cast<std::size_t>(n), 0), ends(static_cast<std::size_t>(n), 0);
  std::vector<std::thread> readers;
  for (int k = 0; k < n; ++k)
    readers.emplace_back([&, k] {
      std::vector<double> mine;
      for (;;) {
        const auto m = subs[static_cast<std::size_t>(k)]->read(done ? 3.0 : 30.0);
        if (!m) break;
        const auto now = Clock::now();
        const json j = json::parse(*m);
        if (j["type"] == "frame") {
          const double seq = j["seq"].get<double>();
          const double sent = std::chrono::duration<double>(t0.time_since_epoch()).count() + (seq + 1) / 30.0;
          mine.push_back(std::chrono::duration<double>(now.time_since_epoch()).count() - sent);
          ++frames[static_cast<std::size_t>(k)];
        } else if (j["type"] == "end") {
          ends[static_cast<std::size_t>(k)] = j["frames"].get<std::size_t>();
          break;
        }
      }
      std::lock_guard<std::mutex> l(mu);
      latencies.insert(latencies.end(), mine.begin(), mine.end());
    });

  // One sender, every 20 ms a 320-sample datagram per stream, paced on the wall clock.
  boost::asio::io_context io;
  boost::asio::ip::udp::socket sock(io, boost::asio::ip::udp::v4());
  sock.set_option(boost::asio::socket_base::send_buffer_size(4 << 20));
  const boost::asio::ip::udp::endpoint to(boost::asio::ip::make_address("127.0.0.1"), udp);
  const auto chunks = static_cast<std::size_t>(seconds * 50);
  std::vector<std::int16_t> pcm(320);
  double rss_peak = rss_before;
  for (std::size_t c = 0; c < chunks; ++c) {
    std::this_thread::sleep_until(t0 + std::chrono::microseconds(static_cast<std::int64_t>(c * 20000)));
    for (int k = 0; k < n; ++k) {
      const std::size_t first = c * 320;
      const std::size_t off = (first + static_cast<std::size_t>(k) * 7919) % (speech.size() - 320);
      for (std::size_t j = 0; j < 320; ++j) pcm[j] = static_cast<std::int16_t>(std::lrint(speech[off + j] * 32767.0f));
      behave::net::UdpAudioHeader h;
      h.flags = c == 0 ? behave::net::kUdpFlagStart : (c + 1 == chunks ? behave::net::kUdpFlagEnd : 0);
      h.stream_id = static_cast<std::uint32_t>(k + 1);
      h.seq = static_cast<std::uint32_t>(c);
      h.sample_rate = 16000;
      h.sample_count = 320;
      h.first_sample = first;
      const auto dg = behave::net::encode_udp_audio(h, reinterpret_cast<const std::uint8_t*>(pcm.data()), 640);
      boost::system::error_code ec;
      sock.send_to(boost::asio::buffer(dg), to, 0, ec);
    }
    if (c % 50 == 0) rss_peak = std::max(rss_peak, rss_mb(pid));
  }
  done = true;
  for (auto& t : readers) t.join();
  const std::string m = behave::test::http_get(http, "/metrics").body;
  std::sort(latencies.begin(), latencies.end());
  auto pct = [&](double q) { return latencies.empty() ? NAN : latencies[static_cast<std::size_t>(q * (latencies.size() - 1))]; };
  const std::size_t expected = static_cast<std::size_t>(chunks * 320 * 30 / 16000);
  std::size_t total = 0, complete = 0;
  for (int k = 0; k < n; ++k) {
    total += frames[static_cast<std::size_t>(k)];
    complete += frames[static_cast<std::size_t>(k)] == expected;
  }
  std::printf("streams %d, %.0f s each: frames %zu of %zu expected, %zu/%d streams complete\n", n, seconds, total,
              expected * static_cast<std::size_t>(n), complete, n);
  std::printf("audio->frame latency: p50 %.0f ms, p99 %.0f ms, max %.0f ms (announced D %.0f ms)\n", 1000 * pct(0.5),
              1000 * pct(0.99), 1000 * pct(1.0), 1000 * metric(m, "behave_algorithmic_latency_seconds"));
  std::printf("daemon: audio dropped %.2f s, UDP packets ok %.0f, RSS %.0f MB before, %.0f MB peak\n",
              metric(m, "behave_audio_dropped_seconds_total"), metric(m, "behave_udp_ingest_packets_total{result=\"ok\"}"),
              rss_before, rss_peak);
  return complete == static_cast<std::size_t>(n) ? 0 : 1;
}
