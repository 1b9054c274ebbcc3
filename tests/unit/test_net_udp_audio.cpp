// The UDP audio header of protocols.md §3.2, including its worked example.
#include <gtest/gtest.h>

#include "behave/net/udp_audio.hpp"

using namespace behave::net;

TEST(UdpAudio, TheProtocolsExampleParses) {
  // START, stream 7, 16 kHz s16 mono, 320 samples (datagram 672 bytes).
  const std::uint8_t hdr[32] = {0x42, 0x48, 0x56, 0x41, 0x01, 0x01, 0x01, 0x01, 0x07, 0x00, 0x00,
                                0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x3e, 0x00, 0x00, 0x40, 0x01,
                                0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00};
  std::vector<std::uint8_t> d(hdr, hdr + 32);
  d.resize(672, 0);
  UdpAudioPacket p;
  ASSERT_EQ(parse_udp_audio(d.data(), d.size(), p), "");
  EXPECT_EQ(p.header.stream_id, 7u);
  EXPECT_EQ(p.header.sample_rate, 16000u);
  EXPECT_EQ(p.header.sample_count, 320u);
  EXPECT_EQ(p.header.flags, kUdpFlagStart);
  EXPECT_EQ(p.header.format, PcmFormat::s16le);
  EXPECT_EQ(p.payload, d.data() + 32);
  // Round trip through the encoder gives the same bytes.
  const auto e = encode_udp_audio(p.header, p.payload, 640);
  EXPECT_EQ(e, d);
}

TEST(UdpAudio, EveryBadFieldIsNamed) {
  UdpAudioHeader h;
  h.stream_id = 3;
  h.sample_rate = 16000;
  h.sample_count = 2;
  std::vector<std::uint8_t> pcm(4, 0);
  auto make = [&] { return encode_udp_audio(h, pcm.data(), pcm.size()); };
  UdpAudioPacket p;
  auto err = [&](std::vector<std::uint8_t> d) { return parse_udp_audio(d.data(), d.size(), p); };
  EXPECT_EQ(err(make()), "");
  auto d = make();
  d[0] = 'X';
  EXPECT_NE(err(d).find("byte 0: bad magic"), std::string::npos);
  d = make();
  d[4] = 2;
  EXPECT_NE(err(d).find("byte 4: version 2"), std::string::npos);
  d = make();
  d[5] = 3;
  EXPECT_NE(err(d).find("byte 5: format 3"), std::string::npos);
  d = make();
  d[6] = 9;
  EXPECT_NE(err(d).find("byte 6: channels 9"), std::string::npos);
  d = make();
  d[7] = 4;
  EXPECT_NE(err(d).find("byte 7: flags"), std::string::npos);
  d = make();
  d[8] = 0;
  EXPECT_NE(err(d).find("stream_id 0"), std::string::npos);
  h.sample_rate = 96000;
  EXPECT_NE(err(make()).find("sample_rate 96000"), std::string::npos);
  h.sample_rate = 16000;
  d = make();
  d.pop_back();
  EXPECT_NE(err(d).find("header promises 36"), std::string::npos);
  EXPECT_NE(err({0x42, 0x48}).find("shorter than the 32-byte header"), std::string::npos);
  h.sample_count = 0;
  pcm.clear();
  EXPECT_NE(err(make()).find("sample_count 0 without the END flag"), std::string::npos);
  h.flags = kUdpFlagEnd;
  EXPECT_EQ(err(make()), "");
}
