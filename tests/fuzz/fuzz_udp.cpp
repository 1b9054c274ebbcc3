// UDP audio datagrams (protocols.md §3.2) through the socket-free ingest engine, as a sequence:
// each record is [u16 milliseconds since the previous datagram][u16 length][datagram]. Every
// datagram gets exactly one result; accepted datagrams parse; the engine never holds more than
// max_streams streams, and each stream's audio arrives between its start and its end.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "behave/net/udp_audio.hpp"
#include "behave/net/udp_ingest.hpp"
#include "fuzz_check.hpp"

using namespace behave::net;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  UdpIngestConfig cfg;
  cfg.jitter_ms = 40;
  cfg.max_gap_s = 0.5;
  cfg.idle_s = 1.0;
  cfg.max_streams = 3;
  std::map<std::string, bool> open;  // stream → started and not ended
  std::uint64_t samples = 0;
  UdpIngestCallbacks cb;
  cb.on_start = [&](const std::string& s, std::uint64_t epoch, std::uint32_t rate) {
    FUZZ_CHECK(!open[s]);
    FUZZ_CHECK(epoch >= 1);
    FUZZ_CHECK(rate >= 8000 && rate <= 48000);
    open[s] = true;
  };
  cb.on_audio = [&](const std::string& s, const float*, std::size_t n) {
    FUZZ_CHECK(open[s]);
    samples += n;
  };
  cb.on_end = [&](const std::string& s, const std::string& reason) {
    FUZZ_CHECK(open[s]);
    FUZZ_CHECK(!reason.empty());
    open[s] = false;
  };
  UdpIngestEngine engine(cfg, cb);
  auto now = UdpIngestEngine::Clock::time_point{} + std::chrono::hours(1);
  std::uint64_t datagrams = 0;
  std::size_t i = 0;
  while (i + 4 <= size) {
    const unsigned dt_ms = data[i] | (data[i + 1] << 8);
    std::size_t len = data[i + 2] | (data[i + 3] << 8);
    i += 4;
    if (len > size - i) len = size - i;
    now += std::chrono::milliseconds(dt_ms);
    engine.service(now);
    const UdpIngestResult r = engine.on_datagram(data + i, len, now, "fuzz");
    ++datagrams;
    if (r == UdpIngestResult::ok) {
      UdpAudioPacket p;
      FUZZ_CHECK(parse_udp_audio(data + i, len, p).empty());
    }
    i += len;
    const UdpIngestStats st = engine.stats();
    FUZZ_CHECK(st.open_streams <= cfg.max_streams);
    std::uint64_t counted = 0;
    for (auto c : st.packets) counted += c;
    FUZZ_CHECK(counted == datagrams);
  }
  engine.service(now + std::chrono::seconds(10));  // every idle stream ends
  engine.end_all("shutdown");
  for (const auto& [s, is_open] : open) FUZZ_CHECK(!is_open);
  return 0;
}
