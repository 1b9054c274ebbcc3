// Sliding-window generation over a whole sequence (model.md §10): window j ends at frame
// e_j = hop·j + hop − 1 and covers the 120 frames before it; frames before the start and
// after the end are filled with the bundle's silence features; frame t takes the weighted
// mean, in normalised units, of the predictions of the windows with t ≤ e_j ≤ e_{j*(t)},
// j*(t) = min{j : e_j ≥ t + L}. The daemon's streaming path uses the same grid and weights.
// Thread safety: reentrant; the Model is shared read-only.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "behave/core/model.hpp"
#include "behave/core/postprocess.hpp"

namespace behave::core {

struct StitchOptions {
  int hop_frames = 9;
  int lookahead_frames = 0;  // L, 0 … window − hop + … ≤ 111 at the defaults
  enum class Weights { uniform, hann } weights = Weights::uniform;
  InferenceOptions inference;
  int batch = 16;            // windows per inference call
};

// Validates the options against the model's window (errors name the option and the range).
void check_stitch_options(const StitchOptions& o, int window_frames);

// features: raw 27-value frames (frame-major, as the extractor emits them). Returns one
// behaviour frame per input frame, raw OpenFace units, before post-processing.
std::vector<BehaviourVec> generate_sequence(const Model& model, const std::vector<std::array<float, 27>>& features,
                                            const StitchOptions& options,
                                            const std::function<void(double)>& progress = {});

}  // namespace behave::core
