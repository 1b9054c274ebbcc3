// The UDP audio ingest datagram (protocols.md §3.2): a 32-byte little-endian header, then
// interleaved PCM. parse_udp_audio() validates every field and names the first bad one.
// Thread safety: pure functions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace behave::net {

inline constexpr std::size_t kUdpAudioHeaderBytes = 32;
inline constexpr std::uint8_t kUdpFlagStart = 0x01, kUdpFlagEnd = 0x02;

enum class PcmFormat : std::uint8_t { s16le = 1, f32le = 2 };

struct UdpAudioHeader {
  std::uint8_t version = 1;
  PcmFormat format = PcmFormat::s16le;
  std::uint8_t channels = 1;
  std::uint8_t flags = 0;
  std::uint32_t stream_id = 0;
  std::uint32_t seq = 0;
  std::uint32_t sample_rate = 0;
  std::uint16_t sample_count = 0;
  std::uint64_t first_sample = 0;

  std::size_t bytes_per_sample() const { return format == PcmFormat::s16le ? 2 : 4; }
  std::size_t payload_bytes() const { return std::size_t(sample_count) * channels * bytes_per_sample(); }
};

struct UdpAudioPacket {
  UdpAudioHeader header;
  const std::uint8_t* payload = nullptr;  // points into the datagram
};

// Returns an empty string and fills `out` when the datagram is valid; otherwise a message
// naming the field and the byte offset, e.g. "byte 6: channels 9, must be 1-8".
std::string parse_udp_audio(const std::uint8_t* data, std::size_t size, UdpAudioPacket& out);

// Serialises a header followed by `payload` (for senders and tests).
std::vector<std::uint8_t> encode_udp_audio(const UdpAudioHeader& h, const std::uint8_t* payload,
                                           std::size_t payload_size);

}  // namespace behave::net
