// A small generated corpus for training tests: synthetic "speech" (harmonic syllables of
// random pitch, length and loudness, separated by pauses) whose behaviour track is a known
// function of its own 27 features, written as NAME.wav + NAME.csv in OpenFace 2.x format.
#pragma once

#include <cstdint>
#include <string>

namespace behave::test {

struct SynthCorpusSpec {
  int files = 6;
  double seconds = 15.0;
  std::uint32_t seed = 7;
};

// Writes the corpus into `dir` (created). The behaviour of frame t depends only on the
// features of frames t and t − 1..t − 4 (through the deltas), so a model can learn it.
void write_synth_corpus(const std::string& dir, const SynthCorpusSpec& spec = {});

}  // namespace behave::test
