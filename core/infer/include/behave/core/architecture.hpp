// The networks' hyper-parameters (model.md §2–§5), without LibTorch: what the manifest records
// and what the trainer and loaders configure.
// Thread safety: plain values.
#pragma once

#include <cstdint>
#include <string>

#include "behave/core/behaviour.hpp"

namespace behave::core {

enum class ModelKind { aed, ed, cgan };

// "aed_unet1d", "ed_unet1d", "cgan_conv" (the manifest's architecture.name).
std::string architecture_name(ModelKind k);
// "aed", "ed", "cgan" (the command line's --model).
std::string model_kind_name(ModelKind k);

struct Architecture {
  ModelKind kind = ModelKind::aed;
  int inputs = 27;            // speech features
  int gaze = 8, head = 3, au = 17;  // output groups, concatenated in this order (28)
  // AED/ED: encoder widths are base_width·{1, 2, 4, 8, 8}; the paper's base width is 64.
  int base_width = 64;
  int kernel = 3;
  double dropout = 0.4;
  std::string upsampling = "linear_align_corners";
  // Discriminator head: "patch" (1×1 conv per position, any T ≥ 8), "time_linear"
  // (the original Linear(T/8 → 1), ties D to the window length), "pool" (time mean, linear).
  std::string disc_head = "patch";
  // CGAN (m1).
  int noise_size = 10;
  int hidden_size = 64;
  int window_frames = kWindowFrames;  // needed by disc_head "time_linear" only

  int outputs() const { return gaze + head + au; }
};

}  // namespace behave::core
