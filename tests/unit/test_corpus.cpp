// Corpus reading (model.md §11): small corpora of synthetic WAVs and OpenFace-style CSVs built
// in a temporary directory.
#include <gtest/gtest.h>
#include <sndfile.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "behave/core/channels.hpp"
#include "behave/core/corpus.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "wav.hpp"

namespace {

namespace fs = std::filesystem;
using behave::core::Corpus;
using behave::core::CorpusError;
using behave::core::CorpusOptions;
using behave::core::InvalidReason;
using behave::core::load_corpus;

constexpr int kAu01 = 11, kAu02 = 12, kAu04 = 13, kAu12 = 19, kAu45 = 27;
constexpr int kPoseRx = 8, kPoseRy = 9, kGazeAngleX = 6;

// One OpenFace row; `raw` replaces the text of a cell (column name → text).
struct Row {
  double t = 0.0;
  int face = 0;
  double confidence = 0.98;
  int success = 1;
  std::array<double, 28> y{};
  std::map<std::string, std::string> raw;
};

// Plausible behaviour at frame k: unit gaze vectors, small head rotations, AUs within 0.1–2.9.
std::array<double, 28> behaviour(int k) {
  std::array<double, 28> y{};
  for (int e = 0; e < 2; ++e) {
    const double gx = 0.1 * std::sin(0.05 * k + e), gy = 0.15 * std::cos(0.07 * k + e), gz = -1.0;
    const double n = std::sqrt(gx * gx + gy * gy + gz * gz);
    y[3 * e] = gx / n;
    y[3 * e + 1] = gy / n;
    y[3 * e + 2] = gz / n;
  }
  y[6] = 0.1 * std::sin(0.05 * k);
  y[7] = 0.15 * std::cos(0.07 * k);
  for (int c = 0; c < 3; ++c) y[8 + c] = 0.2 * std::sin(0.03 * k + c);
  for (int c = 11; c < 28; ++c) y[c] = std::round(100.0 * (1.5 + 1.4 * std::sin(0.1 * k + c))) / 100.0;
  return y;
}

std::vector<Row> rows_for(int frames, double fps = 30.0) {
  std::vector<Row> rows;
  for (int k = 0; k < frames; ++k) {
    Row r;
    r.t = k / fps;
    r.y = behaviour(k);
    rows.push_back(r);
  }
  return rows;
}

// An OpenFace 2.2 FeatureExtraction header, with a few of its extra columns.
std::vector<std::string> openface_header() {
  std::vector<std::string> h = {"frame", "face_id", "timestamp", "confidence", "success"};
  for (const auto& c : behave::core::output_channels()) {
    const std::string name(c.name);
    if (name == "pose_Rx")
      for (const char* x : {"eye_lmk_x_0", "eye_lmk_x_1", "eye_lmk_y_0", "pose_Tx", "pose_Ty", "pose_Tz"})
        h.emplace_back(x);
    if (name == "AU01_r")
      for (const char* x : {"x_0", "x_1", "y_0", "X_0", "Y_0", "Z_0", "p_scale", "p_rx"}) h.emplace_back(x);
    h.push_back(name);
  }
  for (const char* x : {"AU01_c", "AU02_c", "AU04_c", "AU12_c", "AU25_c", "AU26_c", "AU28_c", "AU45_c"})
    h.emplace_back(x);
  return h;
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string csv_text(const std::vector<Row>& rows, const std::vector<std::string>& header, const std::string& sep) {
  std::string s;
  for (std::size_t i = 0; i < header.size(); ++i) s += (i ? sep : "") + header[i];
  s += "\n";
  char buf[64];
  for (const Row& r : rows) {
    for (std::size_t i = 0; i < header.size(); ++i) {
      const std::string& h = header[i];
      if (i) s += sep;
      if (const auto it = r.raw.find(h); it != r.raw.end()) {
        s += it->second;
        continue;
      }
      if (h == "frame") std::snprintf(buf, sizeof buf, "%ld", std::lround(r.t * 30.0) + 1);
      else if (h == "face_id") std::snprintf(buf, sizeof buf, "%d", r.face);
      else if (h == "timestamp") std::snprintf(buf, sizeof buf, "%.3f", r.t);
      else if (h == "confidence") std::snprintf(buf, sizeof buf, "%.2f", r.confidence);
      else if (h == "success") std::snprintf(buf, sizeof buf, "%d", r.success);
      else if (const auto c = behave::core::output_index(h)) std::snprintf(buf, sizeof buf, "%.6f", r.y[*c]);
      else std::snprintf(buf, sizeof buf, "%.1f", 100.0 + static_cast<double>(i));
      s += buf;
    }
    s += "\n";
  }
  return s;
}

// Speech-like test audio: tones of changing pitch and level, pauses, a little noise.
std::vector<float> speechy(double seconds, std::uint32_t seed, double peak = 0.4) {
  std::vector<float> x;
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> f0(100.0, 240.0), len(0.25, 0.6), lvl(0.3, 1.0);
  const auto n = static_cast<std::size_t>(seconds * 16000);
  while (x.size() < n) {
    const auto tone = behave::test::harmonic_tone(f0(gen), len(gen), peak * lvl(gen));
    x.insert(x.end(), tone.begin(), tone.end());
    x.insert(x.end(), static_cast<std::size_t>(0.1 * 16000), 0.0f);
  }
  x.resize(n);
  const auto noise = behave::test::white_noise(seconds, 0.002, seed + 1);
  for (std::size_t i = 0; i < n && i < noise.size(); ++i) x[i] += noise[i];
  return x;
}

class CorpusTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = behave::test::temp_dir("corpus"); }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string path(const std::string& file) const { return (fs::path(dir_) / file).string(); }
  void wav(const std::string& name, double seconds, std::uint32_t seed = 1, double peak = 0.4) {
    behave::test::write_audio(path(name + ".wav"), speechy(seconds, seed, peak), 16000, 1,
                              SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  }
  void csv(const std::string& name, const std::vector<Row>& rows, const std::vector<std::string>& header,
           const std::string& sep = ", ") {
    write_text(path(name + ".csv"), csv_text(rows, header, sep));
  }
  void csv(const std::string& name, const std::vector<Row>& rows) { csv(name, rows, openface_header()); }
  // A good pair of `seconds` of audio and as many OpenFace rows.
  void pair(const std::string& name, double seconds, std::uint32_t seed = 1) {
    wav(name, seconds, seed);
    csv(name, rows_for(static_cast<int>(std::lround(seconds * 30))));
  }
  static CorpusOptions no_val() {
    CorpusOptions o;
    o.val_fraction = 0.0;
    return o;
  }
  // The CorpusError message of loading, or "" if it loads.
  std::string error_of(const CorpusOptions& o) const {
    try {
      load_corpus(dir_, o);
    } catch (const CorpusError& e) {
      return e.what();
    }
    return "";
  }
  std::string dir_;
};

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

bool any_warning(const Corpus& c, const std::string& part) {
  for (const auto& w : c.warnings)
    if (contains(w, part)) return true;
  return false;
}

std::string all_warnings(const Corpus& c) {
  std::string s;
  for (const auto& w : c.warnings) s += w + "\n";
  return s;
}

std::int64_t reason(const behave::core::CorpusFile& f, InvalidReason r) { return f.invalid[static_cast<int>(r)]; }

// ---------------------------------------------------------------------------------------------

TEST_F(CorpusTest, AlignsRowsOnTheGridAndCutsWindows) {
  pair("a", 6.0);
  int calls = 0;
  const Corpus c = load_corpus(dir_, no_val(), [&](int done, int total, const std::string& name) {
    EXPECT_EQ(done, calls);
    EXPECT_EQ(total, 1);
    EXPECT_EQ(name, "a");
    ++calls;
  });
  EXPECT_EQ(calls, 1);
  ASSERT_EQ(c.files.size(), 1u);
  const auto& f = c.files[0];

  // The features are the front end's, frame for frame; the common part is the shorter stream.
  const auto audio = behave::features::load_audio(path("a.wav"));
  const auto feats = behave::features::extract(audio);
  const std::size_t n = std::min<std::size_t>(feats.frames.size(), 180);
  ASSERT_EQ(f.x.size(), n);
  ASSERT_EQ(f.y.size(), n);
  ASSERT_EQ(f.valid.size(), n);
  EXPECT_EQ(c.frames(), static_cast<std::int64_t>(n));
  EXPECT_NEAR(c.hours(), n / 30.0 / 3600.0, 1e-12);
  EXPECT_DOUBLE_EQ(f.audio_s, 6.0);
  EXPECT_NEAR(f.csv_s, 6.0, 1e-9);
  for (std::size_t k = 0; k < n; ++k) {
    EXPECT_EQ(f.x[k], feats.frames[k].v) << k;
    EXPECT_EQ(f.valid[k], 1) << k;
    const auto y = behaviour(static_cast<int>(k));
    for (std::size_t ch = 0; ch < 28; ++ch) EXPECT_NEAR(f.y[k][ch], y[ch], 1e-6) << k << " " << ch;
  }
  for (int r = 0; r < static_cast<int>(InvalidReason::count); ++r) EXPECT_EQ(f.invalid[r], 0);

  // 120-frame windows every 9 frames, all training (val_fraction 0).
  const std::size_t expected = (n - 120) / 9 + 1;
  ASSERT_EQ(c.train.size(), expected);
  EXPECT_TRUE(c.val.empty());
  for (std::size_t i = 0; i < c.train.size(); ++i) {
    EXPECT_EQ(c.train[i].file, 0);
    EXPECT_EQ(c.train[i].start, static_cast<int>(9 * i));
  }
  EXPECT_EQ(c.windows_dropped, 0);
  EXPECT_EQ(c.files_skipped, 0);
  EXPECT_EQ(c.name, fs::path(dir_).filename().string());
  EXPECT_FALSE(c.split_hash.empty());
  EXPECT_TRUE(contains(c.summary(), "windows: " + std::to_string(expected) + " training")) << c.summary();

  CorpusOptions o = no_val();
  o.hop_frames = 20;
  o.window_frames = 60;
  const Corpus c2 = load_corpus(dir_, o);
  ASSERT_EQ(c2.train.size(), (n - 60) / 20 + 1);
  EXPECT_EQ(c2.train.back().start, static_cast<int>(20 * (c2.train.size() - 1)));
}

TEST_F(CorpusTest, ReadsPlainCommasShuffledRowsAndCrLf) {
  wav("a", 5.0);
  auto rows = rows_for(150);
  std::mt19937 gen(3);
  std::shuffle(rows.begin(), rows.end(), gen);
  std::string text = csv_text(rows, openface_header(), ",");
  std::string crlf;
  for (const char ch : text) crlf += ch == '\n' ? std::string("\r\n") : std::string(1, ch);
  write_text(path("a.csv"), "\xEF\xBB\xBF" + crlf);
  const Corpus c = load_corpus(dir_, no_val());
  ASSERT_EQ(c.files.size(), 1u);
  const auto& f = c.files[0];
  for (std::size_t k = 0; k < f.valid.size(); ++k) {
    ASSERT_EQ(f.valid[k], 1);
    EXPECT_NEAR(f.y[k][kAu12], behaviour(static_cast<int>(k))[kAu12], 1e-6);
  }
}

TEST_F(CorpusTest, AudioLongerThanVideoUsesTheCommonPart) {
  wav("a", 6.0);
  csv("a", rows_for(170));  // 5.667 s
  const Corpus c = load_corpus(dir_, no_val());
  EXPECT_EQ(c.files.at(0).valid.size(), 170u);
  EXPECT_TRUE(any_warning(c, "a.wav lasts 6.000 s, a.csv covers 5.667 s; using the common 5.667 s"))
      << all_warnings(c);
}

TEST_F(CorpusTest, CountsEachInvalidReasonAndDropsWindows) {
  wav("a", 20.0);  // invalid frames in the first 11 s, clean windows after
  auto rows = rows_for(600);
  rows[50].success = 0;
  rows[90].confidence = 0.5;
  rows[130].raw["AU01_r"] = "nan";
  rows[300].raw["gaze_angle_x"] = "-inf";
  rows[170].y[kAu12] = 6.0;
  rows[210].y[kPoseRy] = 4.0;
  for (int i = 3; i < 6; ++i) rows[250].y[i] *= 1.5;
  rows[330].success = 0;  // also NaN: counted once, under its first reason
  rows[330].raw["AU04_r"] = "nan";
  rows.erase(rows.begin() + 10);  // frame 10 has no row
  csv("a", rows);

  const std::set<int> bad = {10, 50, 90, 130, 170, 210, 250, 300, 330};
  CorpusOptions o = no_val();
  const Corpus c = load_corpus(dir_, o);
  const auto& f = c.files.at(0);
  const std::size_t n = f.valid.size();
  EXPECT_EQ(reason(f, InvalidReason::missing_row), 1);
  EXPECT_EQ(reason(f, InvalidReason::no_success), 2);
  EXPECT_EQ(reason(f, InvalidReason::low_confidence), 1);
  EXPECT_EQ(reason(f, InvalidReason::non_finite), 2);
  EXPECT_EQ(reason(f, InvalidReason::au_range), 1);
  EXPECT_EQ(reason(f, InvalidReason::pose_range), 1);
  EXPECT_EQ(reason(f, InvalidReason::gaze_norm), 1);
  EXPECT_EQ(c.invalid_frames()[static_cast<int>(InvalidReason::no_success)], 2);
  for (std::size_t k = 0; k < n; ++k) {
    EXPECT_EQ(f.valid[k], bad.count(static_cast<int>(k)) ? 0 : 1) << k;
    if (!f.valid[k]) {
      for (const float v : f.y[k]) EXPECT_EQ(v, 0.0f);
    }
  }
  EXPECT_TRUE(contains(c.summary(), "missing_row 1, no_success 2, low_confidence 1, non_finite 2")) << c.summary();

  auto expect_windows = [&](const Corpus& corpus, int max_invalid) {
    std::vector<int> kept;
    std::int64_t dropped = 0;
    for (std::size_t s = 0; s + 120 <= n; s += 9) {
      int inside = 0;
      for (const int b : bad) inside += (b >= static_cast<int>(s) && b < static_cast<int>(s + 120)) ? 1 : 0;
      if (inside > max_invalid) ++dropped;
      else kept.push_back(static_cast<int>(s));
    }
    ASSERT_EQ(corpus.train.size(), kept.size());
    for (std::size_t i = 0; i < kept.size(); ++i) EXPECT_EQ(corpus.train[i].start, kept[i]);
    EXPECT_EQ(corpus.windows_dropped, dropped);
    EXPECT_GT(dropped, 0);
  };
  expect_windows(c, 0);
  o.max_invalid_frames_per_window = 2;
  expect_windows(load_corpus(dir_, o), 2);

  // Every window dropped: no training window left.
  rows = rows_for(600);
  for (int k = 0; k < 600; k += 60) rows[k].success = 0;
  csv("a", rows);
  const std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "no training window left")) << e;
  EXPECT_TRUE(contains(e, "no_success 10")) << e;
}

TEST_F(CorpusTest, MinConfidenceIsAnOption) {
  wav("a", 6.0);
  auto rows = rows_for(180);
  rows[20].confidence = 0.85;
  csv("a", rows);
  CorpusOptions o = no_val();
  EXPECT_EQ(reason(load_corpus(dir_, o).files.at(0), InvalidReason::low_confidence), 0);
  o.min_confidence = 0.9;
  EXPECT_EQ(reason(load_corpus(dir_, o).files.at(0), InvalidReason::low_confidence), 1);
}

TEST_F(CorpusTest, UsesFaceZeroWhenSeveralFaces) {
  wav("a", 6.0);
  std::vector<Row> rows;
  for (const Row& r : rows_for(180)) {
    rows.push_back(r);
    Row other = r;
    other.face = 1;
    other.y[kAu01] = 3.3;
    rows.push_back(other);
  }
  csv("a", rows);
  const Corpus c = load_corpus(dir_, no_val());
  EXPECT_TRUE(any_warning(c, "a.csv: 2 faces (face_id 0, 1); using face 0 only")) << all_warnings(c);
  const auto& f = c.files.at(0);
  for (std::size_t k = 0; k < f.valid.size(); ++k) {
    ASSERT_EQ(f.valid[k], 1);
    EXPECT_NEAR(f.y[k][kAu01], behaviour(static_cast<int>(k))[kAu01], 1e-6);
  }
  for (auto& r : rows) r.face += 1;
  csv("a", rows);
  EXPECT_TRUE(contains(error_of(no_val()), "a.csv: several faces (face_id 1, 2) and no face 0"));
}

// ---------------------------------------------------------------------------------------------
// Split

class SplitTest : public CorpusTest {
 protected:
  void SetUp() override {
    CorpusTest::SetUp();
    cache_ = behave::test::temp_dir("corpus-cache");
    for (int i = 0; i < 12; ++i) pair(name(i), 4.3, static_cast<std::uint32_t>(i + 1));
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(cache_, ec);
    CorpusTest::TearDown();
  }
  static std::string name(int i) { return std::string("f") + static_cast<char>('a' + i); }
  Corpus load(std::uint64_t seed, double val_fraction = 0.25) {
    CorpusOptions o;
    o.seed = seed;
    o.val_fraction = val_fraction;
    o.cache_dir = cache_;
    return load_corpus(dir_, o);
  }
  static std::vector<bool> flags(const Corpus& c) {
    std::vector<bool> v;
    for (const auto& f : c.files) v.push_back(f.validation);
    return v;
  }
  static void expect_windows_follow_files(const Corpus& c) {
    for (const auto& w : c.train) EXPECT_FALSE(c.files[w.file].validation);
    for (const auto& w : c.val) EXPECT_TRUE(c.files[w.file].validation);
    std::size_t n_val = 0;
    for (const auto& f : c.files) n_val += f.validation;
    EXPECT_EQ(c.val.size(), n_val);  // one window per file here
    EXPECT_EQ(c.train.size(), c.files.size() - n_val);
  }
  std::string cache_;
};

TEST_F(SplitTest, IsDeterministicAndSeeded) {
  const Corpus a = load(1), b = load(1);
  EXPECT_EQ(flags(a), flags(b));
  EXPECT_EQ(a.split_hash, b.split_hash);
  EXPECT_EQ(a.split_hash.size(), 16u);
  expect_windows_follow_files(a);
  std::set<std::string> hashes = {a.split_hash};
  for (std::uint64_t seed = 2; seed <= 6; ++seed) {
    const Corpus c = load(seed);
    hashes.insert(c.split_hash);
    const auto v = flags(c);
    const auto n_val = std::count(v.begin(), v.end(), true);
    EXPECT_GE(n_val, 1);
    EXPECT_LE(n_val, 11);
    expect_windows_follow_files(c);
  }
  EXPECT_GE(hashes.size(), 4u);  // the seed changes the split
  // The names differ only in their last letter; each still gets its own draw.
  // (A weak hash sends all 12 one way, and the at-least-one rule then leaves 1 or 11.)
  int mixed = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    const auto v = flags(load(seed, 0.5));
    const auto n_val = std::count(v.begin(), v.end(), true);
    mixed += (n_val >= 2 && n_val <= 10) ? 1 : 0;
  }
  EXPECT_GE(mixed, 9);
  const auto none = flags(load(1, 0.0));
  EXPECT_EQ(std::count(none.begin(), none.end(), true), 0);
}

TEST_F(SplitTest, IsSpeakerDisjointAndExplicitSplitWins) {
  std::string json = R"({"name": "test corpus", "description": "synthetic", "licence": "CC0",
    "openface_version": "2.2.0", "files": {)";
  for (int i = 0; i < 12; ++i)
    json += std::string(i ? "," : "") + "\"" + name(i) + "\": {\"speaker\": \"s" + std::to_string(i % 4) + "\"}";
  json += "}}";
  write_text(path("corpus.json"), json);
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    const Corpus c = load(seed, 0.3);
    EXPECT_EQ(c.name, "test corpus");
    EXPECT_EQ(c.licence, "CC0");
    EXPECT_EQ(c.openface_version, "2.2.0");
    std::map<std::string, std::set<bool>> by_speaker;
    std::set<bool> sides;
    for (const auto& f : c.files) {
      by_speaker[f.speaker].insert(f.validation);
      sides.insert(f.validation);
    }
    ASSERT_EQ(by_speaker.size(), 4u);
    for (const auto& [s, v] : by_speaker) EXPECT_EQ(v.size(), 1u) << "speaker " << s << " seed " << seed;
    EXPECT_EQ(sides.size(), 2u) << "seed " << seed;
    expect_windows_follow_files(c);
  }

  // Explicit split wins over the hash, whatever the seed.
  write_text(path("corpus.json"),
             R"({"files": {"fa": {"split": "val"}, "fb": {"split": "train"}, "fc": {"split": "val"}}})");
  std::set<std::string> hashes;
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    const Corpus c = load(seed, 0.5);
    EXPECT_TRUE(c.files[0].validation && c.files[0].explicit_split);
    EXPECT_FALSE(c.files[1].validation);
    EXPECT_TRUE(c.files[1].explicit_split);
    EXPECT_TRUE(c.files[2].validation);
    EXPECT_FALSE(c.files[3].explicit_split);
    hashes.insert(c.split_hash);
  }
  EXPECT_GT(hashes.size(), 1u);
  write_text(path("corpus.json"), R"({"files": {"fa": {"split": "train"}, "fb": {"split": "train"}}})");
  const Corpus all_train_explicit = load(1, 0.0);
  for (const auto& f : all_train_explicit.files) EXPECT_FALSE(f.validation);

  // One speaker for every file: split by file, with a warning.
  json = R"({"files": {)";
  for (int i = 0; i < 12; ++i) json += std::string(i ? "," : "") + "\"" + name(i) + "\": {\"speaker\": \"solo\"}";
  write_text(path("corpus.json"), json + "}}");
  const Corpus solo = load(1, 0.3);
  EXPECT_TRUE(any_warning(solo, "all files are from speaker solo: the split is by file")) << all_warnings(solo);
  const auto v = flags(solo);
  EXPECT_GE(std::count(v.begin(), v.end(), true), 1);
}

TEST_F(CorpusTest, TwoFilesAlwaysGiveOneTrainingAndOneValidationFile) {
  pair("a", 4.3, 1);
  pair("b", 4.3, 2);
  for (std::uint64_t seed = 1; seed <= 30; ++seed)
    for (const double frac : {0.01, 0.2, 0.99}) {
      CorpusOptions o;
      o.cache_dir = path("cache");
      o.seed = seed;
      o.val_fraction = frac;
      const Corpus c = load_corpus(dir_, o);
      ASSERT_EQ(c.files.size(), 2u);
      EXPECT_NE(c.files[0].validation, c.files[1].validation) << "seed " << seed << " fraction " << frac;
      EXPECT_EQ(c.train.size(), 1u);
      EXPECT_EQ(c.val.size(), 1u);
    }
}

// ---------------------------------------------------------------------------------------------
// Normaliser

TEST_F(CorpusTest, NormaliserUsesOnlyTrainingWindowFrames) {
  wav("t", 6.0, 1, 0.3);
  auto rows = rows_for(180);
  for (auto& r : rows) r.y[kAu45] = 0.0;  // constant on the training frames
  rows[176].y[kAu02] = 4.0;               // valid, but after the last window
  rows[60].confidence = 0.2;              // invalid frame with an extreme value
  rows[60].y[kAu04] = 4.8;
  csv("t", rows);
  wav("v", 6.0, 2, 0.95);  // louder audio and extreme behaviour in the validation file
  rows = rows_for(180);
  for (auto& r : rows) {
    r.y[kAu01] = 4.9;
    r.y[kPoseRx] = 3.0;
    r.y[kAu45] = 2.0;
  }
  csv("v", rows);
  write_text(path("corpus.json"), R"({"files": {"t": {"split": "train"}, "v": {"split": "val"}}})");

  CorpusOptions o;
  o.max_invalid_frames_per_window = 1;
  const Corpus c = load_corpus(dir_, o);
  ASSERT_EQ(c.files.size(), 2u);
  const auto& t = c.files[0];
  ASSERT_EQ(t.name, "t");
  ASSERT_TRUE(c.files[1].validation);
  ASSERT_FALSE(c.val.empty());

  std::vector<bool> covered(t.valid.size(), false);
  for (const auto& w : c.train) {
    ASSERT_EQ(w.file, 0);
    for (int k = w.start; k < w.start + 120; ++k) covered[static_cast<std::size_t>(k)] = true;
  }
  ASSERT_FALSE(covered[176]);
  std::array<double, 27> xlo, xhi;
  std::array<double, 28> ylo, yhi;
  xlo.fill(1e300);
  xhi.fill(-1e300);
  ylo.fill(1e300);
  yhi.fill(-1e300);
  for (std::size_t k = 0; k < t.valid.size(); ++k) {
    if (!covered[k] || !t.valid[k]) continue;
    for (int i = 0; i < 27; ++i) {
      xlo[i] = std::min(xlo[i], double(t.x[k][i]));
      xhi[i] = std::max(xhi[i], double(t.x[k][i]));
    }
    for (int i = 0; i < 28; ++i) {
      ylo[i] = std::min(ylo[i], double(t.y[k][i]));
      yhi[i] = std::max(yhi[i], double(t.y[k][i]));
    }
  }
  for (int i = 0; i < 27; ++i) {
    EXPECT_EQ(c.input_range[i].min, xlo[i]) << i;
    EXPECT_EQ(c.input_range[i].max, xhi[i]) << i;
  }
  for (int i = 0; i < 28; ++i) {
    if (i == kAu45) continue;
    EXPECT_EQ(c.output_range[i].min, ylo[i]) << i;
    EXPECT_EQ(c.output_range[i].max, yhi[i]) << i;
  }
  EXPECT_LT(c.output_range[kAu01].max, 3.0);
  EXPECT_LT(c.output_range[kAu02].max, 3.0);
  EXPECT_LT(c.output_range[kAu04].max, 3.0);
  EXPECT_LT(c.output_range[kPoseRx].max, 0.3);
  EXPECT_EQ(c.output_range[kAu45].min, 0.0);
  EXPECT_EQ(c.output_range[kAu45].max, 1.0);
  EXPECT_TRUE(any_warning(c, "output AU45_r is constant (0) on the training frames")) << all_warnings(c);
  for (const auto& r : c.input_range) EXPECT_GT(r.max, r.min);
}

// ---------------------------------------------------------------------------------------------
// Errors and warnings

TEST_F(CorpusTest, UnpairedFilesAreSkippedWithAWarning) {
  pair("good", 5.0);
  wav("lonely", 2.0);
  csv("orphan", rows_for(30));
  write_text(path("README.txt"), "not part of the corpus");
  const Corpus c = load_corpus(dir_, no_val());
  EXPECT_EQ(c.files.size(), 1u);
  EXPECT_EQ(c.files_skipped, 2);
  EXPECT_EQ(c.files_unpaired, 2);
  EXPECT_TRUE(any_warning(c, "lonely.wav has no lonely.csv; skipped")) << all_warnings(c);
  EXPECT_TRUE(any_warning(c, "orphan.csv has no orphan.wav; skipped")) << all_warnings(c);
  EXPECT_TRUE(contains(c.summary(), "2 skipped (2 unpaired, 0 bad)")) << c.summary();
}

TEST_F(CorpusTest, MissingColumnNamesFileAndColumn) {
  wav("a", 5.0);
  auto h = openface_header();
  std::erase(h, "AU12_r");
  csv("a", rows_for(150), h);
  const std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv: missing column AU12_r")) << e;
}

TEST_F(CorpusTest, OffGridTimestampNamesFileAndLine) {
  wav("a", 5.0);
  auto rows = rows_for(150);
  rows[5].t = 0.160;  // line 7 (header is line 1)
  csv("a", rows);
  std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:7: timestamp 0.160 is off the 30 fps grid")) << e;

  csv("a", rows_for(125, 25.0));
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:3: timestamp 0.040 is off the 30 fps grid")) << e;

  // 29.97 fps: OpenFace's 3-decimal timestamps drift off the grid within a second.
  csv("a", rows_for(149, 29.97));
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "is off the 30 fps grid")) << e;
  EXPECT_TRUE(contains(e, "convert the video to 30 fps")) << e;
}

// A row far after the others would make a track of every frame in between (fuzz_openface_csv: a
// row at 1e8 s asked for 335 GB): more than 60 s without rows is an error naming the line.
TEST_F(CorpusTest, AMinuteWithoutRowsIsAnErrorNamingTheLine) {
  wav("a", 5.0);
  auto rows = rows_for(150);
  rows[149].t = 100.0 + 149.0 / 30.0;  // line 151
  csv("a", rows);
  std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:151: timestamp 104.967 leaves 100.000 s without rows after the row at 4.933 s (at most 60 s")) << e;
  rows = rows_for(150);
  for (auto& r : rows) r.t += 61.0;  // the first row at 61 s
  csv("a", rows);
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:2: timestamp 61.000 leaves 61.000 s without rows from the start")) << e;
  rows = rows_for(150);
  rows[149].t = 59.0 + 148.0 / 30.0;  // 59 s of missing rows: allowed (missing_row frames)
  csv("a", rows);
  EXPECT_FALSE(contains(error_of(no_val()), "without rows")) << error_of(no_val());
}

TEST_F(CorpusTest, DuplicateRowIsAnError) {
  wav("a", 5.0);
  auto rows = rows_for(150);
  const Row again = rows[10];
  rows.insert(rows.begin() + 11, again);  // lines 12 and 13 are frame 10
  csv("a", rows);
  const std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:13: duplicate row for grid frame 10 (timestamp 0.333), already given at line 12"))
      << e;
}

TEST_F(CorpusTest, BadCellsNameFileLineAndColumn) {
  wav("a", 5.0);
  auto rows = rows_for(150);
  rows[3].raw["AU04_r"] = "abc";
  csv("a", rows);
  std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:5: column AU04_r (field ")) << e;
  EXPECT_TRUE(contains(e, "\"abc\" is not a number")) << e;

  rows = rows_for(150);
  rows[7].raw["confidence"] = "";
  csv("a", rows);
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:9: column confidence (field 4): empty cell")) << e;

  rows = rows_for(150);
  rows[2].success = 2;
  csv("a", rows);
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:4: column success (field 5): \"2\" must be 0 or 1")) << e;

  rows = rows_for(150);
  rows[4].raw["timestamp"] = "nan";
  csv("a", rows);
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:6: timestamp nan is not a time")) << e;

  std::string text = csv_text(rows_for(150), openface_header(), ", ");
  text.insert(text.find('\n', text.find('\n') + 1), ", 7");  // line 2 has one field too many
  write_text(path("a.csv"), text);
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.csv:2: " + std::to_string(openface_header().size() + 1) + " fields, the header has")) << e;
}

TEST_F(CorpusTest, LengthMismatchWarnsOrFails) {
  wav("a", 6.0);
  csv("a", rows_for(189));  // 6.3 s of video
  Corpus c = load_corpus(dir_, no_val());
  EXPECT_TRUE(any_warning(c, "a: a.wav lasts 6.000 s, a.csv covers 6.300 s; using the common")) << all_warnings(c);
  EXPECT_LE(c.files.at(0).valid.size(), 180u);

  csv("a", rows_for(240));  // 8 s of video
  const std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a: a.wav lasts 6.000 s but a.csv covers 8.000 s")) << e;
  EXPECT_TRUE(contains(e, "max_length_mismatch_s = 0.5")) << e;

  CorpusOptions o = no_val();
  o.max_length_mismatch_s = 2.5;
  c = load_corpus(dir_, o);
  EXPECT_TRUE(any_warning(c, "a.csv covers 8.000 s")) << all_warnings(c);

  // skip_bad_files: the bad file becomes a warning, the others load.
  pair("b", 5.0, 2);
  o = no_val();
  o.skip_bad_files = true;
  c = load_corpus(dir_, o);
  ASSERT_EQ(c.files.size(), 1u);
  EXPECT_EQ(c.files[0].name, "b");
  EXPECT_EQ(c.files_bad, 1);
  EXPECT_EQ(c.files_skipped, 1);
  EXPECT_TRUE(any_warning(c, "skipped: a: a.wav lasts 6.000 s but a.csv covers 8.000 s")) << all_warnings(c);
}

TEST_F(CorpusTest, EmptyCorpusAndTooShortCorpusAreErrors) {
  std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "empty corpus: no NAME.wav + NAME.csv pair")) << e;
  wav("only", 2.0);
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "empty corpus")) << e;
  EXPECT_TRUE(contains(e, "1 unpaired")) << e;

  csv("only", rows_for(60));
  e = error_of(no_val());
  EXPECT_TRUE(contains(e, "too short for one window of 120 frames (4.00 s): the longest file, only, has")) << e;

  e.clear();
  try {
    load_corpus(path("nonexistent"), no_val());
  } catch (const CorpusError& err) {
    e = err.what();
  }
  EXPECT_TRUE(contains(e, "nonexistent: not a directory")) << e;

  // Every file bad and skipped.
  write_text(path("only.csv"), "");
  CorpusOptions o = no_val();
  o.skip_bad_files = true;
  e = error_of(o);
  EXPECT_TRUE(contains(e, "no usable file: the only pair was skipped as bad (first: only.csv: empty file")) << e;
}

TEST_F(CorpusTest, ShortFileAmongLongerOnesOnlyWarns) {
  pair("long", 5.0);
  pair("short", 2.0, 2);
  const Corpus c = load_corpus(dir_, no_val());
  EXPECT_EQ(c.files.size(), 2u);
  EXPECT_TRUE(any_warning(c, "short: ")) << all_warnings(c);
  EXPECT_TRUE(any_warning(c, "is shorter than one window (120 frames)")) << all_warnings(c);
}

TEST_F(CorpusTest, CorpusJsonIsValidatedStrictly) {
  pair("a", 5.0);
  const auto expect_error = [&](const std::string& json, const std::string& part) {
    write_text(path("corpus.json"), json);
    const std::string e = error_of(no_val());
    EXPECT_TRUE(contains(e, "corpus.json") && contains(e, part)) << json << "\n -> " << e;
  };
  expect_error(R"({"nmae": "x"})",
               "corpus.json: nmae: unknown key; did you mean \"name\"? (allowed here: name, description, licence, openface_version, "
               "files)");
  expect_error(R"({"name": 5})", "corpus.json: name = 5: must be a string");
  expect_error(R"({"files": {"a": {"split": "test"}}})", "files.a.split = \"test\": must be one of \"train\", \"val\"");
  expect_error(R"({"files": {"a": {"speakr": "x"}}})", "files.a.speakr: unknown key; did you mean \"speaker\"? (allowed here: speaker, split)");
  expect_error(R"({"files": {"a": {"speaker": ""}}})", "corpus.json: files.a.speaker = \"\": must not be empty");
  expect_error(R"({"files": {"a": "s1"}})", "files.a = \"s1\": must be an object");
  expect_error(R"({"files": []})", "files = []: must be an object");
  expect_error(R"([1, 2])", "(root) = [1,2]: must be an object");
  expect_error("{\n  \"name\": \n}", "corpus.json:3:1: invalid JSON");
  expect_error("{\"name\": \"x\",\xff}", "invalid JSON");
  EXPECT_FALSE(contains(error_of(no_val()), "\xff"));  // raw input bytes are escaped

  write_text(path("corpus.json"), R"({"files": {"ghost": {"speaker": "s1"}}})");
  const Corpus c = load_corpus(dir_, no_val());
  EXPECT_TRUE(any_warning(c, "corpus.json: files.ghost: no pair ghost.wav + ghost.csv in the corpus; ignored"))
      << all_warnings(c);
}

TEST_F(CorpusTest, GarbageInputsGiveErrorsNotCrashes) {
  wav("a", 5.0);
  const auto expect_error = [&](const std::string& csv_bytes, const std::string& part) {
    write_text(path("a.csv"), csv_bytes);
    const std::string e = error_of(no_val());
    EXPECT_TRUE(contains(e, part)) << part << " -> " << e;
  };
  std::mt19937 gen(7);
  std::string junk(200000, '\0');
  for (auto& ch : junk) ch = static_cast<char>(gen() & 0xff);
  expect_error(junk, "a.csv:1: not an OpenFace CSV header");
  std::string no_newline(std::size_t{3} << 20, 'x');
  expect_error(no_newline, "a.csv:1: line longer than");
  expect_error("", "a.csv: empty file");
  expect_error("\n\n", "a.csv:1: not an OpenFace CSV header");
  const std::string header = csv_text({}, openface_header(), ", ");
  expect_error(header, "a.csv: no data rows after the header");
  expect_error(header + "\n  \n", "a.csv: no data rows after the header");
  expect_error(header + junk.substr(0, 3000) + "\n", " fields, the header has");
  auto h = openface_header();
  h.push_back("timestamp");
  expect_error(csv_text(rows_for(10), h, ", "), "a.csv:1: column timestamp appears twice");
  auto rows = rows_for(150);
  rows[3].raw["timestamp"] = "1e300";
  csv("a", rows);
  expect_error(csv_text(rows, openface_header(), ", "), "a.csv:5: timestamp 1e300 is not a time");
  rows[3].raw["timestamp"] = "-1.0";
  expect_error(csv_text(rows, openface_header(), ", "), "a.csv:5: timestamp -1.0");
  rows = rows_for(150);
  rows[2].raw["face_id"] = "0.5";
  expect_error(csv_text(rows, openface_header(), ", "), "a.csv:4: column face_id (field 2)");
  rows = rows_for(150);
  rows[2].raw["AU01_r"] = "1e999";  // out of double range: +Inf, an invalid frame, not an error
  csv("a", rows);
  EXPECT_EQ(reason(load_corpus(dir_, no_val()).files.at(0), InvalidReason::non_finite), 1);

  // A WAV that is not audio.
  csv("a", rows_for(150));
  write_text(path("a.wav"), "RIFF, but not really");
  const std::string e = error_of(no_val());
  EXPECT_TRUE(contains(e, "a.wav")) << e;
}

TEST_F(CorpusTest, BadOptionsAreErrors) {
  pair("a", 5.0);
  auto expect_error = [&](auto change, const std::string& part) {
    CorpusOptions o = no_val();
    change(o);
    const std::string e = error_of(o);
    EXPECT_TRUE(contains(e, part)) << part << " -> " << e;
  };
  expect_error([](CorpusOptions& o) { o.hop_frames = 0; }, "corpus options: hop_frames = 0: must be 1-120");
  expect_error([](CorpusOptions& o) { o.hop_frames = 121; }, "hop_frames = 121");
  expect_error([](CorpusOptions& o) { o.window_frames = 0; }, "window_frames = 0");
  expect_error([](CorpusOptions& o) { o.val_fraction = 1.0; }, "val_fraction = 1");
  expect_error([](CorpusOptions& o) { o.min_confidence = NAN; }, "min_confidence = nan");
  expect_error([](CorpusOptions& o) { o.max_invalid_frames_per_window = -1; }, "max_invalid_frames_per_window = -1");
  expect_error([](CorpusOptions& o) { o.max_length_mismatch_s = -1; }, "max_length_mismatch_s = -1");
}

// ---------------------------------------------------------------------------------------------
// Feature cache

TEST_F(CorpusTest, CacheHitsGiveIdenticalFeaturesAndDamageIsRecomputed) {
  pair("a", 5.0);
  const std::string cache = path("cache");
  CorpusOptions o = no_val();
  o.cache_dir = cache;
  const Corpus first = load_corpus(dir_, o);
  EXPECT_EQ(first.cache_hits, 0);
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(cache)) files.push_back(e.path());
  ASSERT_EQ(files.size(), 1u);
  const std::string cfile = files[0].string();

  const auto same_features = [&](const Corpus& c) {
    const auto& a = first.files.at(0).x;
    const auto& b = c.files.at(0).x;
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof a[0]) == 0;
  };
  const Corpus second = load_corpus(dir_, o);
  EXPECT_EQ(second.cache_hits, 1);
  EXPECT_TRUE(same_features(second));
  EXPECT_EQ(second.files[0].audio_s, first.files[0].audio_s);
  EXPECT_EQ(second.input_range[0].max, first.input_range[0].max);

  // One flipped byte in the payload: ignored, recomputed, rewritten.
  {
    std::fstream f(cfile, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(200);
    char ch = 0;
    f.read(&ch, 1);
    ch = static_cast<char>(ch ^ 0x5a);
    f.seekp(200);
    f.write(&ch, 1);
  }
  const Corpus third = load_corpus(dir_, o);
  EXPECT_EQ(third.cache_hits, 0);
  EXPECT_TRUE(any_warning(third, "is damaged (checksum mismatch); features recomputed")) << all_warnings(third);
  EXPECT_TRUE(same_features(third));
  EXPECT_EQ(load_corpus(dir_, o).cache_hits, 1);

  // Truncated, empty or junk cache files are never trusted either.
  for (const std::string& junk : {std::string("BHVFEAT1"), std::string(), std::string(5000, 'z')}) {
    write_text(cfile, junk);
    const Corpus c = load_corpus(dir_, o);
    EXPECT_EQ(c.cache_hits, 0);
    EXPECT_TRUE(any_warning(c, "is damaged")) << all_warnings(c);
    EXPECT_TRUE(same_features(c));
  }

  // Another WAV content is another key.
  wav("a", 5.0, 9);
  const Corpus changed = load_corpus(dir_, o);
  EXPECT_EQ(changed.cache_hits, 0);
  EXPECT_FALSE(same_features(changed));
  EXPECT_EQ(std::distance(fs::directory_iterator(cache), fs::directory_iterator()), 2);
}

}  // namespace

// A finite double beyond float range (the fuzzer's -0.0031e309 in gaze_angle_y) used to pass as
// valid and become -inf in the float track; it is non_finite, with its column named. The text
// entry point (parse_behaviour_csv) gives the same track as the file one.
TEST_F(CorpusTest, AValueBeyondFloatRangeIsNonFiniteAndTextEqualsFile) {
  auto rows = rows_for(30);
  rows[5].raw["gaze_angle_y"] = "-0.0031e309";
  csv("a", rows);
  const std::string path = dir_ + "/a.csv";
  const behave::core::BehaviourTrack t = behave::core::read_behaviour_csv(path);
  ASSERT_EQ(t.valid.size(), 30u);
  EXPECT_EQ(t.valid[5], 0);
  EXPECT_EQ(t.invalid[static_cast<int>(InvalidReason::non_finite)], 1);
  EXPECT_EQ(t.first_non_finite, path + ":7: column gaze_angle_y");
  for (std::size_t k = 0; k < t.y.size(); ++k)
    for (const float v : t.y[k]) EXPECT_TRUE(std::isfinite(v)) << k;

  std::ifstream in(path, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const behave::core::BehaviourTrack m = behave::core::parse_behaviour_csv(text, path);
  EXPECT_EQ(m.name, t.name);
  EXPECT_EQ(m.y, t.y);
  EXPECT_EQ(m.valid, t.valid);
  EXPECT_EQ(m.invalid, t.invalid);
  EXPECT_EQ(m.first_non_finite, t.first_non_finite);
  EXPECT_EQ(m.csv_s, t.csv_s);
}
