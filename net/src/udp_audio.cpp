#include "behave/net/udp_audio.hpp"

#include <cstring>

namespace behave::net {

namespace {
template <class T>
T read_le(const std::uint8_t* p) {
  T v = 0;
  for (std::size_t i = 0; i < sizeof(T); ++i) v |= static_cast<T>(static_cast<T>(p[i]) << (8 * i));
  return v;
}
template <class T>
void write_le(std::uint8_t* p, T v) {
  for (std::size_t i = 0; i < sizeof(T); ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
}  // namespace

std::string parse_udp_audio(const std::uint8_t* d, std::size_t size, UdpAudioPacket& out) {
  if (size < kUdpAudioHeaderBytes)
    return std::to_string(size) + " bytes: shorter than the 32-byte header";
  if (std::memcmp(d, "BHVA", 4) != 0) return "byte 0: bad magic, expected \"BHVA\"";
  UdpAudioHeader h;
  h.version = d[4];
  if (h.version != 1) return "byte 4: version " + std::to_string(h.version) + ", must be 1";
  if (d[5] != 1 && d[5] != 2) return "byte 5: format " + std::to_string(d[5]) + ", must be 1 (s16le) or 2 (f32le)";
  h.format = static_cast<PcmFormat>(d[5]);
  h.channels = d[6];
  if (h.channels < 1 || h.channels > 8) return "byte 6: channels " + std::to_string(h.channels) + ", must be 1-8";
  h.flags = d[7];
  if (h.flags & ~(kUdpFlagStart | kUdpFlagEnd)) return "byte 7: flags " + std::to_string(h.flags) + ", only bits 0-1 may be set";
  h.stream_id = read_le<std::uint32_t>(d + 8);
  if (h.stream_id == 0) return "byte 8: stream_id 0, must be non-zero";
  h.seq = read_le<std::uint32_t>(d + 12);
  h.sample_rate = read_le<std::uint32_t>(d + 16);
  if (h.sample_rate < 8000 || h.sample_rate > 48000)
    return "byte 16: sample_rate " + std::to_string(h.sample_rate) + ", must be 8000-48000";
  h.sample_count = read_le<std::uint16_t>(d + 20);
  if (h.sample_count == 0 && !(h.flags & kUdpFlagEnd)) return "byte 20: sample_count 0 without the END flag";
  if (read_le<std::uint16_t>(d + 22) != 0) return "byte 22: reserved field must be 0";
  h.first_sample = read_le<std::uint64_t>(d + 24);
  const std::size_t expect = kUdpAudioHeaderBytes + h.payload_bytes();
  if (size != expect)
    return std::to_string(size) + " bytes: header promises " + std::to_string(expect) + " (32 + " +
           std::to_string(h.sample_count) + " samples x " + std::to_string(h.channels) + " channels x " +
           std::to_string(h.bytes_per_sample()) + " bytes)";
  out.header = h;
  out.payload = d + kUdpAudioHeaderBytes;
  return {};
}

std::vector<std::uint8_t> encode_udp_audio(const UdpAudioHeader& h, const std::uint8_t* payload,
                                           std::size_t payload_size) {
  std::vector<std::uint8_t> b(kUdpAudioHeaderBytes + payload_size, 0);
  std::memcpy(b.data(), "BHVA", 4);
  b[4] = h.version;
  b[5] = static_cast<std::uint8_t>(h.format);
  b[6] = h.channels;
  b[7] = h.flags;
  write_le(b.data() + 8, h.stream_id);
  write_le(b.data() + 12, h.seq);
  write_le(b.data() + 16, h.sample_rate);
  write_le(b.data() + 20, h.sample_count);
  write_le(b.data() + 24, h.first_sample);
  if (payload_size) std::memcpy(b.data() + kUdpAudioHeaderBytes, payload, payload_size);
  return b;
}

}  // namespace behave::net
