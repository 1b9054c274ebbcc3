// Frame pacing at the frontends of a running behaved (issue 13): the arrival times of one
// stream's frames at a WebSocket subscriber (/v1/frames), a Greta ZeroMQ subscriber (the
// "OpenFace2 Output Stream Reader" protocol) and a VMC receiver (OSC over UDP), and the
// inter-frame intervals they see: p50, p99, max, and bursts (intervals under 10 ms: frames that
// arrive together instead of 1/30 s apart).
//
// Usage: pacing HTTP_PORT ZMQ_PORT VMC_PORT STREAM SECONDS [INGEST_SPEED]
//   STREAM        the stream the WebSocket subscriber follows ("mic" for the file source)
//   INGEST_SPEED  if given, the driver itself ingests the sample speech over /v1/ingest as
//                 stream STREAM at this many times real time (e.g. 8), looped, for SECONDS
// Prints one line per receiver; exits 1 if a receiver got fewer than half the expected frames.
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <zmq.hpp>

#include "behave/features/audio.hpp"
#include "ws_client.hpp"

using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

struct Arrivals {
  std::string name;
  std::vector<double> t;  // seconds since the start of the measurement
};

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void report(const Arrivals& a, double seconds) {
  std::vector<double> d;
  for (std::size_t i = 1; i < a.t.size(); ++i) d.push_back(1000.0 * (a.t[i] - a.t[i - 1]));
  if (d.size() < 2) {
    std::printf("%-10s %6zu frames: too few to measure\n", a.name.c_str(), a.t.size());
    return;
  }
  std::vector<double> s = d;
  std::sort(s.begin(), s.end());
  auto pct = [&](double q) { return s[static_cast<std::size_t>(std::lround(q * double(s.size() - 1)))]; };
  const auto bursts = std::count_if(d.begin(), d.end(), [](double x) { return x < 10.0; });
  const auto gaps = std::count_if(d.begin(), d.end(), [](double x) { return x > 50.0; });
  std::printf("%-10s %6zu frames (%.1f fps)  interval ms: p1 %5.1f  p50 %5.1f  p99 %5.1f  max %6.1f  bursts(<10 ms) %ld  gaps(>50 ms) %ld\n",
              a.name.c_str(), a.t.size(), double(a.t.size()) / seconds, pct(0.01), pct(0.5), pct(0.99), s.back(), bursts,
              gaps);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 6 && argc != 7) {
    std::fprintf(stderr, "usage: %s HTTP_PORT ZMQ_PORT VMC_PORT STREAM SECONDS [INGEST_SPEED]\n", argv[0]);
    return 2;
  }
  const auto http = static_cast<std::uint16_t>(std::stoi(argv[1]));
  const int zmq_port = std::stoi(argv[2]), vmc_port = std::stoi(argv[3]);
  const std::string stream = argv[4];
  const double seconds = std::stod(argv[5]);
  const double speed = argc == 7 ? std::stod(argv[6]) : 0.0;

  std::atomic<bool> stop{false};
  const auto t0 = Clock::now();
  Arrivals ws{"websocket", {}}, greta{"greta-zmq", {}}, vmc{"vmc-osc", {}};

  // WebSocket subscriber: frame messages of STREAM.
  behave::test::WsClient sub;
  if (!sub.connect(http, "/v1/frames?stream=" + stream)) {
    std::fprintf(stderr, "pacing: cannot subscribe: %s\n", sub.error().c_str());
    return 1;
  }
  std::thread ws_thread([&] {
    while (!stop) {
      const auto m = sub.read(0.2);
      if (!m) continue;
      if (m->find("\"type\":\"frame\"") != std::string::npos) ws.t.push_back(since(t0));
    }
  });

  // Greta: DATA messages (neutral frames included: Greta plays whatever arrives).
  zmq::context_t ctx(1);
  zmq::socket_t zsub(ctx, zmq::socket_type::sub);
  zsub.set(zmq::sockopt::subscribe, "");
  zsub.set(zmq::sockopt::rcvtimeo, 200);
  zsub.connect("tcp://127.0.0.1:" + std::to_string(zmq_port));
  std::thread zmq_thread([&] {
    while (!stop) {
      zmq::message_t msg;
      if (!zsub.recv(msg, zmq::recv_flags::none)) continue;
      if (msg.size() >= 5 && std::memcmp(msg.data(), "DATA:", 5) == 0) greta.t.push_back(since(t0));
    }
  });

  // VMC: one OSC bundle (or a first message) per frame; a frame's bundles arrive back to back, so
  // a new frame is a datagram more than 5 ms after the previous one.
  const int udp = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(vmc_port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::bind(udp, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    std::perror("pacing: bind the VMC port");
    return 1;
  }
  timeval tv{0, 200000};
  ::setsockopt(udp, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::thread vmc_thread([&] {
    char buf[65536];
    double last = -1;
    while (!stop) {
      if (::recv(udp, buf, sizeof buf, 0) <= 0) continue;
      const double t = since(t0);
      if (last < 0 || t - last > 0.005) vmc.t.push_back(t);
      last = t;
    }
  });

  // The ingest, if asked: the sample speech at `speed` times real time, 20 ms messages.
  std::thread ingest_thread;
  if (speed > 0) {
    ingest_thread = std::thread([&] {
      const auto audio = behave::features::load_audio(BEHAVE_SAMPLE_WAV);
      behave::test::WsClient in;
      if (!in.connect(http, "/v1/ingest")) {
        std::fprintf(stderr, "pacing: ingest: %s\n", in.error().c_str());
        return;
      }
      in.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le","stream":")" + stream + R"("})");
      std::vector<std::int16_t> pcm(320);
      const auto start = Clock::now();
      std::size_t sent = 0;
      // The audio of `seconds` of the session at `speed` (frames then play for the rest of it).
      const std::size_t total = static_cast<std::size_t>(seconds * 16000);
      while (!stop && sent < total) {
        for (std::size_t j = 0; j < 320; ++j)
          pcm[j] = static_cast<std::int16_t>(std::lrint(audio[(sent + j) % audio.size()] * 32767.0f));
        if (!in.send_binary(pcm.data(), pcm.size() * 2)) break;
        sent += 320;
        std::this_thread::sleep_until(start + std::chrono::duration<double>(double(sent) / 16000.0 / speed));
        while (in.read(0)) {
        }  // frames back: not measured here
      }
      in.send_text(R"({"type":"stop"})");
      while (!stop && in.read(0.2)) {
      }
    });
  }

  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  stop = true;
  ws_thread.join();
  zmq_thread.join();
  vmc_thread.join();
  if (ingest_thread.joinable()) ingest_thread.join();
  ::close(udp);

  // The first second is the start (hello, the first hop, Greta's neutral frames before the
  // stream): measure from 2 s on.
  int status = 0;
  for (Arrivals* r : {&ws, &greta, &vmc}) {
    std::vector<double> kept;
    for (double t : r->t)
      if (t >= 2.0) kept.push_back(t);
    r->t = kept;
    report(*r, seconds - 2.0);
    if (double(r->t.size()) < 0.5 * 30 * (seconds - 2.0)) status = 1;
  }
  return status;
}
