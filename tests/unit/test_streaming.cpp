// Streaming invariance: chunked input gives exactly the whole-file output; frames are
// emitted no later than the declared look-ahead allows.
#include <gtest/gtest.h>

#include <random>

#include "behave/features/extractor.hpp"
#include "wav.hpp"

using namespace behave::features;

namespace {
Features run_chunked(const std::vector<float>& x, std::size_t chunk) {
  ExtractorOptions o;
  o.keep_lld = true;
  Extractor ex(o);
  Features f;
  for (std::size_t p = 0; p < x.size(); p += chunk) {
    ex.accept(x.data() + p, std::min(chunk, x.size() - p));
    ex.pull(f.frames);  // pull while streaming, as the daemon does
    ex.pull_lld(f.lld);
  }
  ex.finish();
  ex.pull(f.frames);
  ex.pull_lld(f.lld);
  return f;
}
}  // namespace

class Chunks : public ::testing::TestWithParam<std::size_t> {};

TEST_P(Chunks, ChunkedInputGivesIdenticalOutput) {
  const auto x = behave::test::read_reference_wav(behave::test::data_path("libri_all.wav"));
  static const Features whole = extract(x);
  const Features f = run_chunked(x, GetParam());
  ASSERT_EQ(f.lld.size(), whole.lld.size());
  ASSERT_EQ(f.frames.size(), whole.frames.size());
  for (std::size_t i = 0; i < f.lld.size(); ++i) {
    ASSERT_EQ(f.lld[i].index, i);
    for (int c = 0; c < kNumLld; ++c) ASSERT_EQ(f.lld[i].v[c], whole.lld[i].v[c]) << "row " << i << " col " << c;
  }
  for (std::size_t i = 0; i < f.frames.size(); ++i) {
    ASSERT_EQ(f.frames[i].index, i);
    for (int c = 0; c < kNumFeatures; ++c)
      ASSERT_EQ(f.frames[i].v[c], whole.frames[i].v[c]) << "frame " << i << " col " << c;
  }
}

INSTANTIATE_TEST_SUITE_P(Sizes, Chunks, ::testing::Values(1, 37, 160, 4096));

TEST(Streaming, RandomChunkSizesToo) {
  const auto x = behave::test::read_reference_wav(behave::test::data_path("espeak_set.wav"));
  const Features whole = extract(x);
  ExtractorOptions o;
  Extractor ex(o);
  std::mt19937 gen(5);
  std::uniform_int_distribution<std::size_t> len(1, 3000);
  std::vector<FeatureFrame> frames;
  for (std::size_t p = 0; p < x.size();) {
    const std::size_t n = std::min(len(gen), x.size() - p);
    ex.accept(x.data() + p, n);
    p += n;
    ex.pull(frames);
  }
  ex.finish();
  ex.pull(frames);
  ASSERT_EQ(frames.size(), whole.frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i)
    for (int c = 0; c < kNumFeatures; ++c) ASSERT_EQ(frames[i].v[c], whole.frames[i].v[c]);
}

TEST(Streaming, FramesArriveWithinTheWorstCaseLookAhead) {
  // Frame i (ending at (i+1)/30 s) must be out once the audio reaches its end plus the declared
  // worst-case look-ahead (460 ms), without finish().
  const auto x = behave::test::read_reference_wav(behave::test::data_path("libri_all.wav"));
  Extractor ex;
  const double worst_s = ex.total_lookahead_ms(true) / 1000.0;
  std::vector<FeatureFrame> frames;
  std::uint64_t typical_late = 0, checked = 0;
  for (std::size_t p = 0; p < x.size(); p += 160) {
    ex.accept(x.data() + p, std::min<std::size_t>(160, x.size() - p));
    const double t = double(ex.samples_accepted()) / kSampleRateHz;
    // Every frame that ended at least worst_s ago is out.
    const auto due = static_cast<std::uint64_t>(std::max(0.0, std::floor((t - worst_s) * kFps)));
    ASSERT_GE(ex.frames_ready(), due) << "at t = " << t;
    const auto due_typ = static_cast<std::uint64_t>(std::max(0.0, std::floor((t - 0.09) * kFps)));
    ++checked;
    typical_late += ex.frames_ready() < due_typ;
  }
  // The typical figure holds most of the time on speech.
  EXPECT_LT(double(typical_late) / checked, 0.25);
}
