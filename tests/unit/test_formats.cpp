// Byte-exact tests of the output-format writers against protocols.md §2.2, §4.1, §4.2 and §5.
#include "behave/core/formats.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

using namespace behave::core;

namespace {

// §4.1, copied verbatim from protocols.md.
const std::string kHeader =
    "HEADER:frame,face_id,timestamp,confidence,success,gaze_0_x,gaze_0_y,gaze_0_z,gaze_1_x,gaze_1_y,"
    "gaze_1_z,gaze_angle_x,gaze_angle_y,pose_Tx,pose_Ty,pose_Tz,pose_Rx,pose_Ry,pose_Rz,AU01_r,AU02_r,"
    "AU04_r,AU05_r,AU06_r,AU07_r,AU09_r,AU10_r,AU12_r,AU14_r,AU15_r,AU17_r,AU20_r,AU23_r,AU25_r,"
    "AU26_r,AU45_r,AU01_c,AU02_c,AU04_c,AU05_c,AU06_c,AU07_c,AU09_c,AU10_c,AU12_c,AU14_c,AU15_c,"
    "AU17_c,AU20_c,AU23_c,AU25_c,AU26_c,AU45_c";
const std::string kData =
    "DATA:124,0,4.100,1.00,1,0.100372,0.050186,-0.993683,0.080444,0.050277,-0.995490,0.091,0.050,0.0,"
    "0.0,0.0,0.051,-0.119,0.020,0.50,0.30,0.00,0.20,1.20,0.40,0.00,0.10,2.10,0.30,0.00,0.20,0.00,0.00,"
    "1.50,0.80,0.00,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1";
// §2.2, copied verbatim.
const std::string kFrameJson =
    "{\"type\":\"frame\",\"seq\":123,\"t\":4.116667,\"au\":[0.5,0.3,0.0,0.2,1.2,0.4,0.0,0.1,2.1,0.3,"
    "0.0,0.2,0.0,0.0,1.5,0.8,0.0],\"head\":[0.0512,-0.1187,0.0203],\"gaze\":[0.1004,0.0502,-0.9937,"
    "0.0804,0.0503,-0.9955],\"gaze_angle\":[0.0907,0.0505]}";
const std::string kHelloJson =
    "{\"type\":\"hello\",\"v\":1,\"protocol\":\"behave.frames\",\"daemon\":\"behaved/0.1.0\",\"model\":"
    "\"aed-mosi-2022@3f2a9c1e\",\"fps\":30,\"latency_s\":0.537,\"stream\":{\"id\":\"mic\",\"epoch\":1,"
    "\"active\":true,\"source\":\"mic\",\"sample_rate\":16000},\"channels\":{\"au\":[\"AU01_r\","
    "\"AU02_r\",\"AU04_r\",\"AU05_r\",\"AU06_r\",\"AU07_r\",\"AU09_r\",\"AU10_r\",\"AU12_r\","
    "\"AU14_r\",\"AU15_r\",\"AU17_r\",\"AU20_r\",\"AU23_r\",\"AU25_r\",\"AU26_r\",\"AU45_r\"],"
    "\"head\":[\"pose_Rx\",\"pose_Ry\",\"pose_Rz\"],\"gaze\":[\"gaze_0_x\",\"gaze_0_y\",\"gaze_0_z\","
    "\"gaze_1_x\",\"gaze_1_y\",\"gaze_1_z\"],\"gaze_angle\":[\"gaze_angle_x\",\"gaze_angle_y\"]},"
    "\"units\":{\"t\":\"s\",\"au\":\"0-5\",\"head\":\"rad\",\"gaze\":\"unit\",\"gaze_angle\":\"rad\"},"
    "\"coords\":\"openface-camera\",\"frame_time\":\"centre\"}";
const std::string kEndJson =
    "{\"type\":\"end\",\"stream\":\"tts\",\"epoch\":1,\"frames\":300,\"duration_s\":10.0,"
    "\"reason\":\"stop\"}";
// §4.2, copied verbatim.
const std::string kGretaCsvHeader =
    "timestamp,gaze_0_x,gaze_0_y,gaze_0_z,gaze_1_x,gaze_1_y,gaze_1_z,gaze_angle_x,gaze_angle_y,pose_Tx,"
    "pose_Ty,pose_Tz,pose_Rx,pose_Ry,pose_Rz,AU01_r,AU02_r,AU04_r,AU05_r,AU06_r,AU07_r,AU09_r,AU10_r,"
    "AU12_r,AU14_r,AU15_r,AU17_r,AU20_r,AU23_r,AU25_r,AU26_r,AU45_r";
const std::string kGretaCsvRow =
    "4.100,0.100372,0.050186,-0.993683,0.080444,0.050277,-0.995490,0.091,0.050,0.0,0.0,0.0,0.051,"
    "-0.119,0.020,0.50,0.30,0.00,0.20,1.20,0.40,0.00,0.10,2.10,0.30,0.00,0.20,0.00,0.00,1.50,0.80,0.00";

constexpr std::array<float, 17> kAus = {0.5f, 0.3f, 0.0f, 0.2f, 1.2f, 0.4f, 0.0f, 0.1f, 2.1f,
                                        0.3f, 0.0f, 0.2f, 0.0f, 0.0f, 1.5f, 0.8f, 0.0f};

// A full-precision model frame consistent with BOTH examples: unit gaze vectors whose 4-decimal
// rounding is the §2.2 JSON, and gaze angles computed from them as §1.2 defines
// (atan2(m.x, −m.z) = 0.090651, atan2(m.y, −m.z) = 0.050462).
std::array<float, kNumOutputs> example_values() {
  std::array<float, kNumOutputs> v{};
  const float g[6] = {0.100372f, 0.050186f, -0.993683f, 0.080444f, 0.050277f, -0.995490f};
  for (int i = 0; i < 6; ++i) v[i] = g[i];
  const double mx = (g[0] + g[3]) / 2.0, my = (g[1] + g[4]) / 2.0, mz = (g[2] + g[5]) / 2.0;
  v[6] = static_cast<float>(std::atan2(mx, -mz));
  v[7] = static_cast<float>(std::atan2(my, -mz));
  v[8] = 0.0512f;
  v[9] = -0.1187f;
  v[10] = 0.0203f;
  for (int i = 0; i < 17; ++i) v[11 + i] = kAus[i];
  return v;
}

std::vector<std::string> split_lines(const std::string& s) {
  std::vector<std::string> out;
  std::size_t pos = 0;
  while (pos < s.size()) {
    const auto nl = s.find('\n', pos);
    if (nl == std::string::npos) {
      out.push_back(s.substr(pos));
      break;
    }
    out.push_back(s.substr(pos, nl - pos));
    pos = nl + 1;
  }
  return out;
}

std::vector<std::string> split_fields(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string f;
  while (std::getline(ss, f, ',')) out.push_back(f);
  return out;
}

void expect_clean_text(const std::string& s) {
  EXPECT_EQ(s.find('\r'), std::string::npos);
  EXPECT_EQ(s.find("\n\n"), std::string::npos);
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s.back(), '\n');
  EXPECT_NE(static_cast<unsigned char>(s[0]), 0xEF);  // no UTF-8 BOM
}

// Every CSV data field is plain fixed-point or an integer: no exponent, NaN/Inf or negative zero.
void expect_plain_numbers(const std::vector<std::string>& lines) {
  static const std::regex number(R"(-?[0-9]+(\.[0-9]+)?)");
  static const std::regex negative_zero(R"(-0(\.0+)?)");
  for (std::size_t i = 1; i < lines.size(); ++i)
    for (const auto& f : split_fields(lines[i])) {
      EXPECT_TRUE(std::regex_match(f, number)) << "line " << i << ": '" << f << "'";
      EXPECT_FALSE(std::regex_match(f, negative_zero)) << "line " << i << ": '" << f << "'";
    }
}

}  // namespace

TEST(Formats, ZmqHeaderByteExact) {
  EXPECT_EQ(greta_zmq_header(), kHeader);
  EXPECT_EQ(split_fields(openface_columns()).size(), 53u);
}

TEST(Formats, ZmqDataReproducesSpecExample) {
  EXPECT_EQ(greta_zmq_data(124, example_values()), kData);
  EXPECT_EQ(split_fields(kData.substr(5)).size(), 53u);
}

TEST(Formats, FrameJsonReproducesSpecExample) {
  // From the full-precision frame …
  EXPECT_EQ(frame_json({123, example_values()}), kFrameJson);
  // … and from the JSON's own (4-decimal) values: the JSON output is unchanged, since
  // renormalising them moves no value by more than 2e-5.
  auto v = example_values();
  const float g[6] = {0.1004f, 0.0502f, -0.9937f, 0.0804f, 0.0503f, -0.9955f};
  for (int i = 0; i < 6; ++i) v[i] = g[i];
  v[6] = 0.0907f;
  v[7] = 0.0505f;
  EXPECT_EQ(frame_json({123, v}), kFrameJson);
}

TEST(Formats, ZmqDataFromJsonValuesFollowsTheRule) {
  // The §4.1 DATA line is NOT derivable from the printed §2.2 values: renormalising the 4-decimal
  // vectors gives 0.100398,… (not 0.100372,…), and 0.0505 rounds to 0.051 (not 0.050). Check the
  // rule (renormalise, then round) rather than the example here.
  auto v = example_values();
  const float g[6] = {0.1004f, 0.0502f, -0.9937f, 0.0804f, 0.0503f, -0.9955f};
  for (int i = 0; i < 6; ++i) v[i] = g[i];
  v[6] = 0.0907f;
  v[7] = 0.0505f;
  const auto f = split_fields(greta_zmq_data(124, v).substr(5));
  ASSERT_EQ(f.size(), 53u);
  for (int e = 0; e < 2; ++e) {
    double n = 0;
    for (int i = 0; i < 3; ++i) n += double(g[3 * e + i]) * double(g[3 * e + i]);
    n = std::sqrt(n);
    for (int i = 0; i < 3; ++i)
      EXPECT_EQ(f[5 + 3 * e + i], format_fixed(double(g[3 * e + i]) / n, 6));
  }
  EXPECT_EQ(f[5], "0.100398");
  EXPECT_EQ(f[6], "0.050199");
  EXPECT_EQ(f[7], "-0.993680");
  EXPECT_EQ(f[8], "0.080399");
  EXPECT_EQ(f[9], "0.050300");
  EXPECT_EQ(f[10], "-0.995493");
  EXPECT_EQ(f[11], "0.091");
  EXPECT_EQ(f[12], "0.051");
}

TEST(Formats, HelloAndEndJsonReproduceSpecExamples) {
  HelloInfo h;
  h.model = "aed-mosi-2022@3f2a9c1e";
  h.latency_s = 0.537;
  EXPECT_EQ(hello_json(h), kHelloJson);
  h.model = std::string(65, 'x');
  EXPECT_THROW(hello_json(h), std::invalid_argument);

  EndInfo e;
  e.stream = "tts";
  e.frames = 300;
  e.duration_s = 10.0;
  EXPECT_EQ(end_json(e), kEndJson);
  e.reason = "bogus";
  EXPECT_THROW(end_json(e), std::invalid_argument);
}

TEST(Formats, NumberRoundingEdgeCases) {
  EXPECT_EQ(format_fixed(0.0005, 3), "0.001");
  EXPECT_EQ(format_fixed(-0.0005, 3), "-0.001");
  EXPECT_EQ(format_fixed(-0.00004, 3), "0.000");
  EXPECT_EQ(format_fixed(-0.00004, 4), "0.0000");
  EXPECT_EQ(format_fixed(-0.0, 3), "0.000");
  EXPECT_EQ(format_fixed(-0.0, 1), "0.0");
  EXPECT_EQ(format_fixed(2.9999999, 3), "3.000");
  EXPECT_EQ(format_fixed(2.9999999, 6), "3.000000");
  EXPECT_EQ(format_fixed(2.9999999, 2), "3.00");
  EXPECT_EQ(format_fixed(1e20, 2), "100000000000000000000.00");  // no exponent
  EXPECT_EQ(format_fixed(1e-20, 6), "0.000000");
  EXPECT_EQ(format_json_number(0.0005, 3), "0.001");
  EXPECT_EQ(format_json_number(-0.00004, 4), "0.0");
  EXPECT_EQ(format_json_number(-0.0, 4), "0.0");
  EXPECT_EQ(format_json_number(2.9999999, 3), "3.0");
  EXPECT_EQ(format_json_number(0.5, 3), "0.5");
  EXPECT_EQ(format_json_number(-0.11870, 4), "-0.1187");
  EXPECT_EQ(format_json_number(10.0, 6), "10.0");
  EXPECT_EQ(format_json_number(1.0 / 60.0, 6), "0.016667");
  EXPECT_THROW(format_fixed(std::nan(""), 3), std::invalid_argument);
  EXPECT_THROW(format_json_number(INFINITY, 3), std::invalid_argument);
}

TEST(Formats, ChannelValuesEdgeCases) {
  auto v = neutral_values();
  v[6] = -0.00004f;  // gaze_angle_x → 0
  v[8] = -0.00004f;  // pose_Rx → 0
  v[11] = -0.2f;     // AU01_r clamped to 0
  v[12] = 7.0f;      // AU02_r clamped to 5
  v[13] = 0.0005f;   // AU04_r: float 0.000500000024 → 0.001 in JSON
  v[14] = 2.9999999f;
  v[15] = -0.0f;
  const std::string j = frame_json({1, v});
  EXPECT_EQ(j,
            "{\"type\":\"frame\",\"seq\":1,\"t\":0.05,\"au\":[0.0,5.0,0.001,3.0,0.0,0.0,0.0,0.0,0.0,"
            "0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],\"head\":[0.0,0.0,0.0],\"gaze\":[0.0,0.0,-1.0,0.0,0.0,"
            "-1.0],\"gaze_angle\":[0.0,0.0]}");
  const auto f = split_fields(greta_zmq_data(1, v, true).substr(5));
  EXPECT_EQ(f[2], "0.000");
  EXPECT_EQ(f[11], "0.000");  // gaze_angle_x
  EXPECT_EQ(f[16], "0.000");  // pose_Rx
  EXPECT_EQ(f[19], "0.00");   // AU01_r
  EXPECT_EQ(f[20], "5.00");
  EXPECT_EQ(f[21], "0.00");
  EXPECT_EQ(f[22], "3.00");
  EXPECT_EQ(f[23], "0.00");  // −0
  // Threshold AU_c: 1 iff AU_r ≥ 1.0 (after clamping).
  EXPECT_EQ(f[36], "0");
  EXPECT_EQ(f[37], "1");
  EXPECT_EQ(f[38], "0");
  EXPECT_EQ(f[39], "1");
  // Default AU_c: all 1.
  const auto d = split_fields(greta_zmq_data(1, v).substr(5));
  for (std::size_t i = 36; i < 53; ++i) EXPECT_EQ(d[i], "1");
}

TEST(Formats, ZmqTimestampsAndNeutral) {
  const auto n = neutral_values();
  EXPECT_EQ(greta_zmq_data(1, n),
            "DATA:1,0,0.000,1.00,1,0.000000,0.000000,-1.000000,0.000000,0.000000,-1.000000,0.000,"
            "0.000,0.0,0.0,0.0,0.000,0.000,0.000,0.00,0.00,0.00,0.00,0.00,0.00,0.00,0.00,0.00,0.00,"
            "0.00,0.00,0.00,0.00,0.00,0.00,0.00,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1");
  auto ts = [&](std::uint64_t fr) { return split_fields(greta_zmq_data(fr, n).substr(5))[2]; };
  EXPECT_EQ(ts(2), "0.033");
  EXPECT_EQ(ts(3), "0.067");
  EXPECT_EQ(ts(31), "1.000");
  EXPECT_EQ(ts(108001), "3600.000");
  EXPECT_EQ(ts(108002), "3600.033");
  EXPECT_THROW(greta_zmq_data(0, n), std::invalid_argument);
}

TEST(Formats, GazeVectorsRenormalised) {
  auto v = neutral_values();
  v[0] = 3.0f;
  v[1] = 0.0f;
  v[2] = -4.0f;  // |(3,0,−4)| = 5
  v[3] = v[4] = v[5] = 0.0f;  // zero vector → neutral
  const auto f = split_fields(greta_zmq_data(1, v).substr(5));
  EXPECT_EQ(f[5], "0.600000");
  EXPECT_EQ(f[6], "0.000000");
  EXPECT_EQ(f[7], "-0.800000");
  EXPECT_EQ(f[8], "0.000000");
  EXPECT_EQ(f[9], "0.000000");
  EXPECT_EQ(f[10], "-1.000000");
}

TEST(Formats, NonFiniteRefused) {
  auto v = neutral_values();
  v[19] = std::numeric_limits<float>::quiet_NaN();  // AU12_r
  try {
    frame_json({42, v});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("AU12_r"), std::string::npos) << m;
    EXPECT_NE(m.find("42"), std::string::npos) << m;
  }
  v[19] = 0;
  v[1] = std::numeric_limits<float>::infinity();
  try {
    greta_zmq_data(7, v);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("gaze_0_y"), std::string::npos) << e.what();
  }
  std::vector<BehaviourFrame> frames = {{0, neutral_values()}, {1, v}};
  std::ostringstream a, b, c;
  EXPECT_THROW(write_openface_csv(a, frames), std::invalid_argument);
  EXPECT_THROW(write_greta_csv(b, frames), std::invalid_argument);
  EXPECT_THROW(write_jsonl(c, frames, "m", 1.0), std::invalid_argument);
}

TEST(Formats, GretaCsvHeaderRowsAndTimestamps) {
  EXPECT_EQ(greta_csv_columns(), kGretaCsvHeader);
  EXPECT_EQ(split_fields(kGretaCsvHeader).size(), 32u);
  // 3 s = 90 frames, centres 1/60 … 179/60 s; 25 fps centres (j + 0.5)/25 within that span:
  // 0.020 … 2.980 → j = 0 … 74 → 75 rows.
  std::vector<BehaviourFrame> frames;
  for (std::uint64_t k = 0; k < 90; ++k) frames.push_back({k, neutral_values()});
  std::ostringstream os;
  write_greta_csv(os, frames);
  const std::string s = os.str();
  expect_clean_text(s);
  const auto lines = split_lines(s);
  ASSERT_EQ(lines.size(), 76u);
  expect_plain_numbers(lines);
  EXPECT_EQ(lines[0], kGretaCsvHeader);
  for (std::size_t j = 0; j < 75; ++j) {
    const auto f = split_fields(lines[j + 1]);
    ASSERT_EQ(f.size(), 32u);
    EXPECT_EQ(f[0], format_fixed((static_cast<double>(j) + 0.5) / 25.0, 3));
    EXPECT_EQ(f[9], "0.0");
    EXPECT_EQ(f[10], "0.0");
    EXPECT_EQ(f[11], "0.0");
  }
  EXPECT_EQ(split_fields(lines[1])[0], "0.020");
  EXPECT_EQ(split_fields(lines[2])[0], "0.060");
  EXPECT_EQ(split_fields(lines[75])[0], "2.980");

  // 1 s (30 frames) → centres ≤ 59/60: j ≤ 24 → 25 rows; a single frame → header only.
  frames.resize(30);
  std::ostringstream one;
  write_greta_csv(one, frames);
  EXPECT_EQ(split_lines(one.str()).size(), 26u);
  frames.resize(1);
  std::ostringstream single;
  write_greta_csv(single, frames);
  EXPECT_EQ(single.str(), kGretaCsvHeader + "\n");
  std::ostringstream empty;
  write_greta_csv(empty, {});
  EXPECT_EQ(empty.str(), kGretaCsvHeader + "\n");
}

TEST(Formats, GretaCsvReproducesSpecRow) {
  std::vector<BehaviourFrame> frames;
  for (std::uint64_t k = 0; k < 150; ++k) frames.push_back({k, example_values()});
  std::ostringstream os;
  write_greta_csv(os, frames);
  const auto lines = split_lines(os.str());
  ASSERT_GT(lines.size(), 103u);
  EXPECT_EQ(lines[103], kGretaCsvRow);  // j = 102: (102.5)/25 = 4.100
}

TEST(Formats, GretaCsvInterpolatesLinearRamp) {
  // pose_Rx(k) = 0.01·k at t_k = (k + 0.5)/30 → at t = (j + 0.5)/25: 0.01·(1.2j + 0.1) = 0.012j + 0.001.
  // AU01_r(k) = k/12 → (1.2j + 0.1)/12 = 0.1j + 0.008333. gaze_angle_y(k) = −0.003·k → −0.0036j − 0.0003.
  // Gaze vectors interpolated between (0,0,−1) and (0.6,0,−0.8) are renormalised.
  std::vector<BehaviourFrame> frames;
  for (std::uint64_t k = 0; k < 60; ++k) {
    auto v = neutral_values();
    v[8] = 0.01f * static_cast<float>(k);
    v[11] = static_cast<float>(k) / 12.0f;
    v[7] = -0.003f * static_cast<float>(k);
    if (k % 2) {
      v[0] = 0.6f;
      v[2] = -0.8f;
    }
    frames.push_back({k, v});
  }
  std::ostringstream os;
  write_greta_csv(os, frames);
  const auto lines = split_lines(os.str());
  ASSERT_EQ(lines.size(), 1u + 50u);  // 2 s → 50 rows
  expect_plain_numbers(lines);
  for (std::size_t j = 0; j < 50; ++j) {
    const auto f = split_fields(lines[j + 1]);
    ASSERT_EQ(f.size(), 32u);
    const double jd = static_cast<double>(j);
    EXPECT_EQ(f[12], format_fixed(0.012 * jd + 0.001, 3)) << j;
    EXPECT_EQ(f[15], format_fixed(0.1 * jd + 1.0 / 120.0, 2)) << j;
    EXPECT_NEAR(std::stod(f[8]), -0.0036 * jd - 0.0003, 0.0005 + 1e-9) << j;
    const double x = std::stod(f[1]), y = std::stod(f[2]), z = std::stod(f[3]);
    EXPECT_NEAR(x * x + y * y + z * z, 1.0, 1e-5) << j;
    EXPECT_EQ(f[4], "0.000000");
    EXPECT_EQ(f[6], "-1.000000");
  }
  // Exact values at a centre: j = 0 (t = 0.020) lies at 0.1 of the way from frame 0 to frame 1.
  {
    const double x = 0.1 * 0.6, z = -(0.9 + 0.1 * 0.8), n = std::sqrt(x * x + z * z);
    const auto f = split_fields(lines[1]);
    EXPECT_EQ(f[1], format_fixed(x / n, 6));
    EXPECT_EQ(f[3], format_fixed(z / n, 6));
  }
  // Non-increasing seq refused.
  std::swap(frames[3], frames[4]);
  std::ostringstream bad;
  EXPECT_THROW(write_greta_csv(bad, frames), std::invalid_argument);
}

TEST(Formats, GretaCsvInterpolatesAcrossSeqGap) {
  // Frames 0 and 6 only (gap): centres 1/60 and 13/60; 25 fps centres 0.020 … 0.180 (j = 0…4).
  auto a = neutral_values(), b = neutral_values();
  b[8] = 1.2f;  // pose_Rx from 0 to 1.2 over 0.2 s → 6·(t − 1/60)
  std::ostringstream os;
  write_greta_csv(os, {{0, a}, {6, b}});
  const auto lines = split_lines(os.str());
  ASSERT_EQ(lines.size(), 6u);
  for (std::size_t j = 0; j < 5; ++j) {
    const double t = (static_cast<double>(j) + 0.5) / 25.0;
    const auto f = split_fields(lines[j + 1]);
    EXPECT_EQ(f[12], format_fixed(6.0 * (t - 1.0 / 60.0), 3)) << j;
  }
}

// The recorder's incremental form: every row is written as soon as the frame after its time has
// arrived (never later), rows never precede their frames, and the file is write_greta_csv's.
TEST(Formats, GretaCsvWriterEmitsEachRowAsSoonAsItsFramesArrive) {
  std::vector<BehaviourFrame> frames;
  for (std::uint64_t k = 0; k < 90; ++k) {
    auto v = neutral_values();
    v[8] = 0.01f * static_cast<float>(k);
    v[19] = static_cast<float>(k % 5);
    frames.push_back({k, v});
  }
  GretaCsvWriter w;
  std::string out = greta_csv_columns() + "\n";
  for (const auto& f : frames) {
    const std::size_t before = out.size();
    w.push(f, out);
    // The rows just written lie before this frame's centre and after the previous frame's.
    for (const auto& line : split_lines(out.substr(before))) {
      const double t = std::stod(split_fields(line)[0]);
      EXPECT_LT(t, f.time_s() + 1e-9) << "frame " << f.seq;
      if (f.seq > 0) {
        EXPECT_GE(t, (static_cast<double>(f.seq) - 0.5) / 30.0 - 0.0005) << "frame " << f.seq << " row " << t;
      }
    }
  }
  w.finish(out);
  std::ostringstream batch;
  write_greta_csv(batch, frames);
  EXPECT_EQ(out, batch.str());
  EXPECT_EQ(split_lines(out).size(), 76u);  // header + 75 rows for 3 s
  EXPECT_THROW(w.push(frames[10], out), std::invalid_argument);  // seq must increase
}

TEST(Formats, OpenFaceCsv) {
  std::vector<BehaviourFrame> frames;
  for (std::uint64_t k = 0; k < 40; ++k) frames.push_back({k, neutral_values()});
  frames.push_back({123, example_values()});
  std::ostringstream os;
  write_openface_csv(os, frames);
  const std::string s = os.str();
  expect_clean_text(s);
  const auto lines = split_lines(s);
  ASSERT_EQ(lines.size(), 42u);
  expect_plain_numbers(lines);
  EXPECT_EQ(lines[0], kHeader.substr(7));  // the 53 columns of §4.1
  for (std::size_t k = 0; k < 40; ++k) {
    const auto f = split_fields(lines[k + 1]);
    ASSERT_EQ(f.size(), 53u);
    EXPECT_EQ(f[0], std::to_string(k + 1));
    EXPECT_EQ(f[1], "0");
    EXPECT_EQ(f[2], format_fixed((static_cast<double>(k) + 0.5) / 30.0, 3));
    EXPECT_EQ(f[3], "1.00");
    EXPECT_EQ(f[4], "1");
  }
  EXPECT_EQ(split_fields(lines[1])[2], "0.017");
  EXPECT_EQ(split_fields(lines[2])[2], "0.050");
  EXPECT_EQ(split_fields(lines[3])[2], "0.083");
  // seq 123 → frame 124, timestamp 123.5/30 = 4.117; values as the §4.1 DATA line, AU_c thresholded.
  EXPECT_EQ(lines[41],
            "124,0,4.117,1.00,1,0.100372,0.050186,-0.993683,0.080444,0.050277,-0.995490,0.091,"
            "0.050,0.0,0.0,0.0,0.051,-0.119,0.020,0.50,0.30,0.00,0.20,1.20,0.40,0.00,0.10,2.10,0.30,"
            "0.00,0.20,0.00,0.00,1.50,0.80,0.00,0,0,0,0,1,0,0,0,1,0,0,0,0,0,1,0,0");
}

TEST(Formats, JsonLines) {
  std::vector<BehaviourFrame> frames = {{0, neutral_values()}, {1, example_values()}};
  std::ostringstream os;
  write_jsonl(os, frames, "aed-mosi-2022@3f2a9c1e", 0.0625, 0.537);
  const std::string s = os.str();
  expect_clean_text(s);
  const auto lines = split_lines(s);
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[0].rfind("{\"type\":\"hello\",\"v\":1,", 0), 0u);
  EXPECT_NE(lines[0].find("\"model\":\"aed-mosi-2022@3f2a9c1e\",\"fps\":30,\"latency_s\":0.537"),
            std::string::npos);
  EXPECT_NE(lines[0].find("\"stream\":{\"id\":\"generate\",\"epoch\":1,\"active\":true,"
                          "\"source\":\"file\",\"sample_rate\":16000}"),
            std::string::npos);
  EXPECT_EQ(lines[1], frame_json(frames[0]));
  EXPECT_EQ(lines[1].rfind("{\"type\":\"frame\",\"seq\":0,\"t\":0.016667,", 0), 0u);
  EXPECT_EQ(lines[2], frame_json(frames[1]));
  EXPECT_EQ(lines[3],
            "{\"type\":\"end\",\"stream\":\"generate\",\"epoch\":1,\"frames\":2,\"duration_s\":0.0625,"
            "\"reason\":\"stop\"}");
}
