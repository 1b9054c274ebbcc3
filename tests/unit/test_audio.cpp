// Audio input: formats, scaling, downmix, resampling (features.md §2).
#include <gtest/gtest.h>

#include <sndfile.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "wav.hpp"

using namespace behave::features;

namespace {
double dominant_frequency(const std::vector<float>& x, int rate, double lo, double hi) {
  double best = 0, best_f = 0;
  for (double f = lo; f <= hi; f += 1.0) {
    double re = 0, im = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      re += x[i] * std::cos(2 * M_PI * f * i / rate);
      im += x[i] * std::sin(2 * M_PI * f * i / rate);
    }
    const double p = re * re + im * im;
    if (p > best) { best = p; best_f = f; }
  }
  return best_f;
}
}  // namespace

TEST(Audio, Pcm16IsScaledBy32767) {
  const auto x = load_audio(behave::test::data_path("libri_0880.wav"));
  const auto ref = behave::test::read_reference_wav(behave::test::data_path("libri_0880.wav"));
  ASSERT_EQ(x.size(), ref.size());
  for (std::size_t i = 0; i < x.size(); ++i) ASSERT_EQ(x[i], ref[i]);
}

TEST(Audio, EveryIntegerAndFloatFormatReadsBack) {
  const std::string dir = behave::test::temp_dir("fmt");
  const auto tone = behave::test::sine(440.0, 0.5, 0.5);
  const std::pair<int, double> formats[] = {
      {SF_FORMAT_WAV | SF_FORMAT_PCM_U8, 1.0 / 100}, {SF_FORMAT_WAV | SF_FORMAT_PCM_16, 1.0 / 30000},
      {SF_FORMAT_WAV | SF_FORMAT_PCM_24, 1e-6},      {SF_FORMAT_WAV | SF_FORMAT_PCM_32, 1e-6},
      {SF_FORMAT_WAV | SF_FORMAT_FLOAT, 1e-7},       {SF_FORMAT_WAV | SF_FORMAT_DOUBLE, 1e-7},
      {SF_FORMAT_FLAC | SF_FORMAT_PCM_16, 1.0 / 30000}, {SF_FORMAT_FLAC | SF_FORMAT_PCM_24, 1e-6}};
  int i = 0;
  for (const auto& [fmt, tol] : formats) {
    const std::string p = dir + "/f" + std::to_string(i++) + ((fmt & SF_FORMAT_FLAC) ? ".flac" : ".wav");
    behave::test::write_audio(p, tone, 16000, 1, fmt);
    AudioInfo info;
    const auto x = load_audio(p, &info);
    ASSERT_EQ(x.size(), tone.size()) << info.format;
    double err = 0;
    for (std::size_t k = 0; k < x.size(); ++k) err = std::max(err, double(std::abs(x[k] - tone[k])));
    EXPECT_LT(err, tol) << info.format;
  }
  std::filesystem::remove_all(dir);
}

TEST(Audio, StereoIsDownmixedByAveraging) {
  const std::string dir = behave::test::temp_dir("stereo");
  std::vector<float> st;
  for (int i = 0; i < 8000; ++i) {
    st.push_back(0.5f);
    st.push_back(-0.25f);
  }
  behave::test::write_audio(dir + "/s.wav", st, 16000, 2, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
  AudioInfo info;
  const auto x = load_audio(dir + "/s.wav", &info);
  EXPECT_EQ(info.channels, 2);
  ASSERT_EQ(x.size(), 8000u);
  for (float v : x) ASSERT_FLOAT_EQ(v, 0.125f);
  std::filesystem::remove_all(dir);
}

TEST(Audio, OtherRatesAreResampledKeepingFrequencyAndDuration) {
  const std::string dir = behave::test::temp_dir("rate");
  for (int rate : {8000, 22050, 44100, 48000}) {
    const auto tone = behave::test::sine(1000.0, 1.0, 0.5, rate);
    const std::string p = dir + "/r" + std::to_string(rate) + ".wav";
    behave::test::write_audio(p, tone, rate, 1, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
    const auto x = load_audio(p);
    EXPECT_NEAR(double(x.size()), 16000.0, 2.0) << rate;
    EXPECT_NEAR(dominant_frequency(std::vector<float>(x.begin() + 2000, x.begin() + 6000), 16000, 950, 1050), 1000.0,
                1.0)
        << rate;
    // Amplitude preserved (band-limited, no gain change): RMS of a 0.5 sine is 0.3536.
    double s = 0;
    for (std::size_t i = 2000; i < 14000; ++i) s += double(x[i]) * x[i];
    EXPECT_NEAR(std::sqrt(s / 12000), 0.5 / std::sqrt(2.0), 2e-3) << rate;
  }
  std::filesystem::remove_all(dir);
}

TEST(Audio, StreamingResamplerEqualsOneShot) {
  const auto tone = behave::test::white_noise(1.0, 0.1, 9, 44100);
  Resampler a(44100), b(44100);
  std::vector<float> whole, chunked;
  a.process(tone.data(), tone.size(), whole);
  a.flush(whole);
  for (std::size_t p = 0; p < tone.size(); p += 441) b.process(tone.data() + p, std::min<std::size_t>(441, tone.size() - p), chunked);
  b.flush(chunked);
  ASSERT_EQ(whole.size(), chunked.size());
  for (std::size_t i = 0; i < whole.size(); ++i) ASSERT_NEAR(whole[i], chunked[i], 1e-6) << i;
}

namespace {
std::vector<unsigned char> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void put_u32(std::vector<unsigned char>& b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b.push_back(static_cast<unsigned char>(v >> (8 * i)));
}
void put_id(std::vector<unsigned char>& b, const char* id) { b.insert(b.end(), id, id + 4); }
// A 16 kHz mono 16-bit WAV of `n` samples with `list` (a whole LIST chunk, or nothing) after fmt.
std::vector<unsigned char> wav_with_list(const std::vector<unsigned char>& list, std::size_t n) {
  std::vector<unsigned char> fmt, b;
  put_id(fmt, "fmt ");
  put_u32(fmt, 16);
  for (unsigned char v : {1, 0, 1, 0}) fmt.push_back(v);  // PCM, 1 channel
  put_u32(fmt, 16000);
  put_u32(fmt, 32000);
  for (unsigned char v : {2, 0, 16, 0}) fmt.push_back(v);
  std::vector<unsigned char> data;
  put_id(data, "data");
  put_u32(data, static_cast<std::uint32_t>(2 * n));
  for (std::size_t i = 0; i < n; ++i) {
    const auto q = static_cast<std::int16_t>(1000 * std::sin(0.1 * static_cast<double>(i)));
    data.push_back(static_cast<unsigned char>(q & 0xff));
    data.push_back(static_cast<unsigned char>((q >> 8) & 0xff));
  }
  put_id(b, "RIFF");
  put_u32(b, static_cast<std::uint32_t>(4 + fmt.size() + list.size() + data.size()));
  put_id(b, "WAVE");
  b.insert(b.end(), fmt.begin(), fmt.end());
  b.insert(b.end(), list.begin(), list.end());
  b.insert(b.end(), data.begin(), data.end());
  return b;
}
std::vector<unsigned char> list_chunk(std::uint32_t declared_sub_size, const std::string& text) {
  std::vector<unsigned char> l;
  put_id(l, "LIST");
  put_u32(l, static_cast<std::uint32_t>(4 + 8 + text.size() + (text.size() & 1)));
  put_id(l, "INFO");
  put_id(l, "ISFT");
  put_u32(l, declared_sub_size);
  l.insert(l.end(), text.begin(), text.end());
  if (text.size() & 1) l.push_back(0);
  return l;
}
std::string refusal(const std::vector<unsigned char>& bytes, const std::string& label) {
  try {
    (void)load_audio_memory(bytes.data(), bytes.size(), label);
  } catch (const AudioError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

// A file in memory reads exactly as the same file on disk.
TEST(Audio, MemoryReaderEqualsFileReader) {
  for (const char* name : {"libri_0870.wav", "synth_tone150.wav"}) {
    const std::string path = std::string(BEHAVE_TEST_DATA_DIR) + "/" + name;
    const auto bytes = read_bytes(path);
    AudioInfo a, b;
    const auto x = load_audio(path, &a);
    const auto y = load_audio_memory(bytes.data(), bytes.size(), name, &b);
    EXPECT_EQ(x, y) << name;
    EXPECT_EQ(a.sample_rate, b.sample_rate);
    EXPECT_EQ(a.frames, b.frames);
    EXPECT_EQ(a.format, b.format);
  }
  EXPECT_NE(refusal({}, "empty.wav").find("empty.wav: empty file"), std::string::npos);
  const std::vector<unsigned char> junk(100, 0x41);
  EXPECT_NE(refusal(junk, "junk.wav").find("junk.wav: not a readable audio file"), std::string::npos);
}

// libsndfile (1.2.0-1.2.2, upstream issue #1118) spins forever in sf_open on a LIST subchunk
// larger than its LIST chunk; the fuzzer found it (tests/fuzz/regressions/audio_file). Such a file
// is refused before libsndfile sees it, from disk and from memory, naming the byte; a WAV with
// well-formed INFO metadata still reads.
TEST(Audio, ListSubchunkLargerThanItsListIsRefusedNotHung) {
  const auto ok = wav_with_list(list_chunk(6, "behave"), 1600);
  EXPECT_EQ(refusal(ok, "ok.wav"), "");
  EXPECT_EQ(load_audio_memory(ok.data(), ok.size(), "ok.wav").size(), 1600u);

  const auto bad = wav_with_list(list_chunk(0xFFFFFFFFu, "behave"), 1600);
  EXPECT_EQ(refusal(bad, "bad.wav"),
            "bad.wav: malformed WAV file: byte 48: LIST subchunk of 4294967295 bytes runs past its LIST chunk (6 bytes left)");
  const std::string dir = ::testing::TempDir();
  const std::string path = dir + "/bad_list.wav";
  {
    std::ofstream out(path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bad.data()), static_cast<std::streamsize>(bad.size()));
  }
  try {
    (void)load_audio(path);
    ADD_FAILURE() << "accepted";
  } catch (const AudioError& e) {
    EXPECT_EQ(std::string(e.what()), path + ": malformed WAV file: byte 48: LIST subchunk of 4294967295 bytes runs past its LIST chunk (6 bytes left)");
  }
  std::filesystem::remove(path);

  const std::string found = std::string(BEHAVE_SOURCE_DIR) +
                            "/tests/fuzz/regressions/audio_file/sf_open_hangs_on_list_subchunk_larger_than_list.wav";
  try {
    (void)load_audio(found);
    ADD_FAILURE() << "accepted";
  } catch (const AudioError& e) {
    EXPECT_NE(std::string(e.what()).find(": malformed WAV file: byte 36: LIST chunk of"), std::string::npos) << e.what();
  }
}

// A file so short that no 16 kHz sample comes out of the resampler (the fuzzer's 2 samples at
// 65535 Hz) is refused, not returned empty.
TEST(Audio, TooShortForOne16kHzSampleIsRefused) {
  const std::string path = ::testing::TempDir() + "/one_sample_48k.wav";
  behave::test::write_audio(path, {0.1f}, 48000, 1, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  try {
    const auto x = load_audio(path);
    ADD_FAILURE() << "accepted, " << x.size() << " samples";
  } catch (const AudioError& e) {
    EXPECT_EQ(std::string(e.what()), path + ": too short: 1 sample(s) at 48000 Hz give no sample at 16 kHz");
  }
  std::filesystem::remove(path);
  const std::string found = std::string(BEHAVE_SOURCE_DIR) +
                            "/tests/fuzz/regressions/audio_file/two_samples_at_65535_hz_resample_to_nothing";
  EXPECT_NE(refusal(read_bytes(found), "x").find("x: too short: 2 sample(s) at 65535 Hz"), std::string::npos);
}

// Float audio a little above full scale is taken as it is; far beyond (the fuzzer's 3.4e38,
// which the resampler turned into ±Inf) is refused with the sample's index and value.
TEST(Audio, FloatSamplesFarBeyondFullScaleAreRefused) {
  const std::string hot = ::testing::TempDir() + "/hot_float.wav";
  behave::test::write_audio(hot, {0.5f, 1.5f, -2.0f, 0.0f}, 16000, 1, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
  const auto x = load_audio(hot);
  ASSERT_EQ(x.size(), 4u);
  EXPECT_FLOAT_EQ(x[1], 1.5f);
  EXPECT_FLOAT_EQ(x[2], -2.0f);
  const std::string bad = ::testing::TempDir() + "/absurd_float.wav";
  behave::test::write_audio(bad, {0.5f, 0.25f, 100.0f, 0.0f}, 22050, 1, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
  try {
    (void)load_audio(bad);
    ADD_FAILURE() << "accepted";
  } catch (const AudioError& e) {
    EXPECT_EQ(std::string(e.what()),
              bad + ": sample 2 (channel 0) is 100.000000; float audio must be within ±16 (24 dB above full scale)");
  }
  std::filesystem::remove(hot);
  std::filesystem::remove(bad);
  const std::string found = std::string(BEHAVE_SOURCE_DIR) +
                            "/tests/fuzz/regressions/audio_file/float_sample_3.4e38_resampled_to_infinity.wav";
  EXPECT_NE(refusal(read_bytes(found), "x").find("float audio must be within ±16"), std::string::npos);
}
