// The vocabulary every part of behave shares: the sizes of the speech-feature and behaviour
// vectors, the frame rate, the model window, and the one behaviour frame type (model.md §1,
// protocols.md §1). Each constant is defined here once; the acoustic ones come from features/,
// which computes them.
// Thread safety: constants and plain values.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "behave/features/extractor.hpp"

namespace behave::core {

// 27 speech features per frame (features.md §6): 9 descriptors, their Δ and ΔΔ.
inline constexpr int kNumInputs = features::kNumFeatures;
// 28 behaviour channels (channels.hpp): 8 gaze, 3 head rotation, 17 AU intensities.
inline constexpr int kNumGaze = 8, kNumHead = 3, kNumAu = 17;
inline constexpr int kNumOutputs = kNumGaze + kNumHead + kNumAu;
// Frames per second of every feature and behaviour sequence: frame k covers [k/30, (k+1)/30) s.
inline constexpr int kFps = features::kFps;
// The models' window: 120 frames (4 s), model.md §1.
inline constexpr int kWindowFrames = 120;

// One frame of raw speech features (features.md §6 order) and of behaviour (OpenFace order,
// OpenFace units).
using FeatureVec = std::array<float, kNumInputs>;
using BehaviourVec = std::array<float, kNumOutputs>;

// A behaviour frame of a stream: its index on the 30 fps grid (from 0 in each stream epoch) and
// its values. Its audio time is the centre of the frame, (seq + 0.5)/30 s (protocols.md §2.2).
struct BehaviourFrame {
  std::uint64_t seq = 0;
  BehaviourVec v{};
  double time_s() const { return (static_cast<double>(seq) + 0.5) / kFps; }
  bool operator==(const BehaviourFrame&) const = default;
};

// The neutral frame of protocols.md §1.1: AUs 0, head 0, both gaze vectors (0,0,−1), angles 0.
BehaviourVec neutral_values();

// What an agent stream's frame shows (conversation.md "Roles and modes"): the agent speaks (the
// behaviour source, as without a partner), listens (silent while its partner speaks) or idles
// (both silent). Announced in every frame of a stream with the conversation layer.
enum class Mode : std::uint8_t { speaking, listening, idle };
inline const char* mode_name(Mode m) {
  return m == Mode::speaking ? "speaking" : m == Mode::listening ? "listening" : "idle";
}

}  // namespace behave::core
