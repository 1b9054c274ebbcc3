// `behave` as a user runs it: help and version, the features command on real files, and every
// kind of bad input getting a clear error and a non-zero exit (never a crash).
#include <gtest/gtest.h>

#include <sndfile.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "behave/features/extractor.hpp"
#include "lld_compare.hpp"
#include "process.hpp"
#include "wav.hpp"

using namespace behave::test;
namespace fs = std::filesystem;

namespace {

class Cli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { dir_ = temp_dir("cli"); }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static std::string path(const std::string& n) { return dir_ + "/" + n; }
  static void write_bytes(const std::string& p, const std::string& bytes) {
    std::ofstream(p, std::ios::binary) << bytes;
  }
  static std::string read_file(const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  // A canonical 44-byte WAV header for PCM 16-bit.
  static std::string wav_header(int channels, std::uint32_t rate, std::uint32_t data_bytes, int bits = 16, int fmt = 1) {
    std::string h = "RIFF";
    auto u32 = [&](std::uint32_t v) { for (int i = 0; i < 4; ++i) h.push_back(char((v >> (8 * i)) & 0xff)); };
    auto u16 = [&](std::uint16_t v) { h.push_back(char(v & 0xff)); h.push_back(char(v >> 8)); };
    u32(36 + data_bytes);
    h += "WAVEfmt ";
    u32(16);
    u16(std::uint16_t(fmt));
    u16(std::uint16_t(channels));
    u32(rate);
    u32(rate * std::uint32_t(channels) * std::uint32_t(bits / 8));
    u16(std::uint16_t(channels * bits / 8));
    u16(std::uint16_t(bits));
    h += "data";
    u32(data_bytes);
    return h;
  }
  // Expects a clean failure: exit 1, no signal, the message naming the file and the problem.
  static void expect_refused(const std::string& file, const std::string& problem) {
    const RunResult r = run_program("behave", {"features", file, "-o", path("out.csv")});
    EXPECT_FALSE(r.timed_out);
    EXPECT_EQ(r.signal, 0) << r.err;
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find(file), std::string::npos) << "message does not name the file: " << r.err;
    EXPECT_NE(r.err.find(problem), std::string::npos) << "expected '" << problem << "' in: " << r.err;
  }
  static inline std::string dir_;
};

}  // namespace

TEST_F(Cli, HelpAndVersionTellTheTruth) {
  RunResult r = run_program("behave", {"--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("features"), std::string::npos);
  r = run_program("behave", {"features", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  for (const char* s : {"--lld", "--output", "30 fps", "100 Hz", "Exit status"}) EXPECT_NE(r.out.find(s), std::string::npos) << s;
  r = run_program("behave", {"--version"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("behave 0.1.0"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(std::string(behave::features::kExtractorVersion)), std::string::npos) << r.out;
}

// `behave` runs features and rules itself and executes behave-torch for the network commands:
// the listing names all six, the network commands' own help and usage errors come through, and
// the version is the same from both halves.
TEST_F(Cli, EveryCommandIsListedAndTheNetworkOnesRunInBehaveTorch) {
  RunResult r = run_program("behave", {"--help"});
  ASSERT_EQ(r.exit_code, 0);
  for (const char* c : {"features", "train", "generate", "rules", "evaluate", "model"})
    EXPECT_NE(r.out.find(std::string("\n  ") + c + " "), std::string::npos) << c << " not listed:\n" << r.out;
  r = run_program("behave", {"generate", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--model"), std::string::npos) << r.out;
  r = run_program("behave", {"evaluate", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--fgd-encoder"), std::string::npos) << r.out;
  EXPECT_EQ(run_program("behave", {"generate"}).exit_code, 2);  // a usage error, from behave-torch
  r = run_program("behave", {"model", "info", path("no-such-bundle")});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("no-such-bundle: not a bundle directory"), std::string::npos) << r.err;
  const RunResult v = run_program("behave", {"--version"}), vt = run_program("behave-torch", {"--version"});
  EXPECT_EQ(v.out, vt.out);
}

// Many inputs: files and directories in, one output each in a directory, on --threads workers.
// Each output is byte for byte what the one-file command writes; a bad file is named; the batch
// stops after it, or with --keep-going does every other file; the exit status is 1 either way.
TEST_F(Cli, ManyInputsGoToAnOutputDirectoryAndABadFileIsNamed) {
  const std::string in = path("batch_in"), out = path("batch_out");
  fs::create_directories(in);
  for (const char* n : {"libri_0880", "libri_0890", "libri_0930"}) fs::copy_file(data_path(std::string(n) + ".wav"), in + "/" + n + ".wav");
  write_bytes(in + "/notes.txt", "not audio: ignored, as it has no audio extension");
  RunResult r = run_program("behave", {"features", in, "-o", out, "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("3 of 3 files"), std::string::npos) << r.out;
  for (const char* n : {"libri_0880", "libri_0890", "libri_0930"}) {
    ASSERT_EQ(run_program("behave", {"features", in + "/" + n + ".wav", "-o", path("one.csv"), "-q"}).exit_code, 0);
    EXPECT_EQ(read_file(out + "/" + n + ".features.csv"), read_file(path("one.csv"))) << n;
  }
  // A file and a directory together, LLDs: NAME.lld.csv.
  r = run_program("behave", {"features", "--lld", in, data_path("libri_0870.wav"), "-o", path("batch_lld"), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(path("batch_lld/libri_0870.lld.csv")));
  EXPECT_TRUE(fs::exists(path("batch_lld/libri_0930.lld.csv")));

  // A truncated file first in name order: named; the batch stops, or goes on with --keep-going.
  write_bytes(in + "/aaa_broken.wav", read_file(data_path("libri_0870.wav")).substr(0, 100));
  fs::remove_all(out);
  r = run_program("behave", {"features", in, "-o", out, "--threads", "1"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("aaa_broken.wav: truncated file"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("stopped after"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out + "/libri_0930.features.csv"));
  r = run_program("behave", {"features", in, "-o", out, "--keep-going"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("failed: " + in + "/aaa_broken.wav"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("3 of 4 files"), std::string::npos) << r.out;
  for (const char* n : {"libri_0880", "libri_0890", "libri_0930"}) EXPECT_TRUE(fs::exists(out + "/" + n + ".features.csv")) << n;

  // Usage problems, named before anything runs.
  r = run_program("behave", {"features", data_path("libri_0880.wav"), data_path("libri_0890.wav")});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("2 inputs need an output directory"), std::string::npos) << r.err;
  write_bytes(path("a_file"), "x");
  r = run_program("behave", {"features", in, "-o", path("a_file")});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("a_file: the directory " + in + " needs an output directory, and this is a file"), std::string::npos) << r.err;
  fs::create_directories(path("other"));
  fs::copy_file(data_path("libri_0880.wav"), path("other/libri_0880.wav"));
  r = run_program("behave", {"features", in, path("other"), "-o", path("clash"), "--keep-going"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("two inputs would write libri_0880.features.csv"), std::string::npos) << r.err;
  fs::create_directories(path("empty_dir"));
  r = run_program("behave", {"features", path("empty_dir"), "-o", path("clash")});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("empty_dir: the directory has no audio file"), std::string::npos) << r.err;

  // behave rules the same way; --seed-per-file gives file k the seed + k of its one-file run.
  fs::remove(in + "/aaa_broken.wav");
  r = run_program("behave", {"rules", in, "-o", path("teacher"), "--seed", "5", "--seed-per-file"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  int k = 0;
  for (const char* n : {"libri_0880", "libri_0890", "libri_0930"}) {
    ASSERT_EQ(run_program("behave", {"rules", in + "/" + n + ".wav", "-o", path("one_r.csv"), "--seed", std::to_string(5 + k++), "-q"})
                  .exit_code,
              0);
    EXPECT_EQ(read_file(path("teacher/") + n + ".csv"), read_file(path("one_r.csv"))) << n;
  }
}

TEST_F(Cli, UsageErrorsExitWith2) {
  EXPECT_EQ(run_program("behave", {}).exit_code, 2);
  EXPECT_EQ(run_program("behave", {"nonsense"}).exit_code, 2);
  EXPECT_EQ(run_program("behave", {"features"}).exit_code, 2);
  EXPECT_EQ(run_program("behave", {"features", data_path("libri_0880.wav"), "--viterbi-buffer", "0"}).exit_code, 2);
}

TEST_F(Cli, FeaturesWritesThe30fpsTable) {
  const RunResult r = run_program("behave", {"features", data_path("libri_0880.wav"), "-o", path("f.csv")});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("frames at 30 fps"), std::string::npos) << r.out;
  const std::string csv = read_file(path("f.csv"));
  std::string header = csv.substr(0, csv.find('\n'));
  std::string expect = "frame,time";
  for (const auto& n : behave::features::feature_names()) expect += "," + n;
  EXPECT_EQ(header, expect);
  const Table t = load_table(path("f.csv"));
  const Table ref = load_table(data_path("libri_0880.30fps.csv"));
  ASSERT_GE(t.at("frame").size(), ref.at("frame").size());
  for (std::size_t i = 0; i < ref.at("frame").size(); ++i) {
    EXPECT_EQ(t.at("frame")[i], double(i));
    EXPECT_NEAR(t.at("time")[i], i / 30.0, 1e-6);
  }
}

TEST_F(Cli, LldTableHasOpenSmilesColumnsAndRows) {
  const RunResult r = run_program("behave", {"features", data_path("libri_0880.wav"), "--lld", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string header = r.out.substr(0, r.out.find('\n'));
  EXPECT_EQ(header, read_file(data_path("libri_0880.lld.csv")).substr(0, header.size()));
  // The first data line's timestamp and row count (K − 3 reference rows are a prefix).
  EXPECT_EQ(r.out.substr(header.size() + 1, 9), "0.000000,");
  const auto lines = std::count(r.out.begin(), r.out.end(), '\n');
  EXPECT_GE(lines - 1, 292);
}

TEST_F(Cli, ResampledStereoInputWorks) {
  const auto tone = harmonic_tone(150.0, 1.5, 0.5, 44100);
  std::vector<float> st;
  for (float v : tone) { st.push_back(v); st.push_back(v); }
  write_audio(path("st44.wav"), st, 44100, 2, SF_FORMAT_WAV | SF_FORMAT_PCM_24);
  const RunResult r = run_program("behave", {"features", path("st44.wav"), "--lld", "-o", path("st.csv")});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("44100 Hz, 2 channels"), std::string::npos) << r.out;
  const Table t = load_table(path("st.csv"));
  EXPECT_NEAR(t.at("F0semitoneFrom27.5Hz_sma3nz")[60], 12 * std::log2(150.0 / 27.5), 0.05);
}

TEST_F(Cli, MissingFile) { expect_refused(path("does-not-exist.wav"), "no such file"); }
// A directory is an input of many files (ManyInputs… below): with -o naming a file it is refused.
TEST_F(Cli, Directory) {
  fs::create_directories(path("dir_in"));
  fs::copy_file(data_path("libri_0880.wav"), path("dir_in/a.wav"), fs::copy_options::overwrite_existing);
  expect_refused(path("dir_in"), "needs an output directory, and .csv names a file");
}

TEST_F(Cli, EmptyFile) {
  write_bytes(path("empty.wav"), "");
  expect_refused(path("empty.wav"), "empty file");
}

TEST_F(Cli, TextFileIsNotAudio) {
  write_bytes(path("notes.wav"), "this is not a wave file, just some text\n");
  expect_refused(path("notes.wav"), "not a readable audio file");
}

TEST_F(Cli, HeaderOnlyHasNoSamples) {
  write_bytes(path("hdr.wav"), wav_header(1, 16000, 0));
  expect_refused(path("hdr.wav"), "no audio samples");
}

TEST_F(Cli, TruncatedData) {
  std::string w = wav_header(1, 16000, 32000);
  w += std::string(1000, '\0');  // 1000 of the promised 32000 bytes
  write_bytes(path("trunc.wav"), w);
  expect_refused(path("trunc.wav"), "truncated");
}

TEST_F(Cli, ZeroChannels) {
  std::string w = wav_header(0, 16000, 3200);
  w += std::string(3200, '\0');
  write_bytes(path("zero-ch.wav"), w);
  const RunResult r = run_program("behave", {"features", path("zero-ch.wav")});
  EXPECT_EQ(r.signal, 0);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find(path("zero-ch.wav")), std::string::npos) << r.err;
}

TEST_F(Cli, AbsurdSampleRates) {
  for (std::uint32_t rate : {1u, 100u, 4000000u}) {
    std::string w = wav_header(1, rate, 3200);
    w += std::string(3200, '\0');
    const std::string p = path("rate" + std::to_string(rate) + ".wav");
    write_bytes(p, w);
    const RunResult r = run_program("behave", {"features", p});
    EXPECT_EQ(r.signal, 0);
    EXPECT_EQ(r.exit_code, 1) << rate << ": " << r.err;
    EXPECT_NE(r.err.find(p), std::string::npos) << r.err;
    EXPECT_TRUE(r.err.find("sample rate") != std::string::npos || r.err.find("not a readable") != std::string::npos)
        << r.err;
  }
}

TEST_F(Cli, NanAndInfSamples) {
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    std::vector<float> x(16000, 0.1f);
    x[12345] = bad;
    const std::string p = path(std::isnan(bad) ? "nan.wav" : "inf.wav");
    write_audio(p, x, 16000, 1, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
    expect_refused(p, "sample 12345");
  }
}

TEST_F(Cli, TooShortForOneFrame) {
  write_audio(path("short.wav"), std::vector<float>(500, 0.1f), 16000, 1, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  expect_refused(path("short.wav"), "too short");
}

TEST_F(Cli, UnwritableOutput) {
  const RunResult r = run_program("behave", {"features", data_path("libri_0880.wav"), "-o", dir_ + "/no/such/dir/x.csv"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("cannot write"), std::string::npos) << r.err;
}

TEST_F(Cli, RandomBytesNeverCrash) {
  std::mt19937 gen(42);
  for (int k = 0; k < 20; ++k) {
    // A valid header followed by garbage, or garbage with a RIFF prefix.
    std::string w = k % 2 ? wav_header(1 + k % 3, 8000 * (1 + k % 6), std::uint32_t(gen() % 100000), k % 4 == 1 ? 32 : 16,
                                       k % 4 == 1 ? 3 : 1)
                          : std::string("RIFF");
    const std::size_t len = gen() % 5000;
    for (std::size_t i = 0; i < len; ++i) w.push_back(char(gen() & 0xff));
    const std::string p = path("fuzz" + std::to_string(k) + ".wav");
    write_bytes(p, w);
    const RunResult r = run_program("behave", {"features", p, "-q", "-o", path("fuzz.csv")});
    EXPECT_FALSE(r.timed_out) << p;
    EXPECT_EQ(r.signal, 0) << p << ": " << r.err;
    EXPECT_TRUE(r.exit_code == 0 || r.exit_code == 1) << p << ": " << r.err;
    if (r.exit_code == 1) {
      EXPECT_NE(r.err.find(p), std::string::npos) << r.err;
    }
  }
}
