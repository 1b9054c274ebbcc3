// The trainer (model.md §6): AED, ED and CGAN with the paper's losses, Adam, the real
// first-order unrolled-GAN step, per-epoch validation, checkpoints and resume, and the
// bundle at the end. LibTorch stays in the .cpp.
// Thread safety: one train() at a time per process (it sets LibTorch's thread count and seed).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "behave/core/architecture.hpp"
#include "behave/core/corpus.hpp"

namespace behave::core {

struct TrainOptions {
  ModelKind kind = ModelKind::aed;
  int epochs = 0;                // 0: enough epochs for max_steps generator steps
  std::int64_t max_steps = 0;    // 0 with epochs = 0: 1000 × ⌈2437/32⌉ = 77,000 (model.md §6.2)
  int batch = 32;
  double lr_g = 0.0, lr_d = 0.0;  // 0: the model's default (AED 1e-3/1e-5, CGAN 1e-5/1e-5, ED 1e-3)
  int unroll = -1;               // -1: the model's default (CGAN 10, AED 0)
  int width = 64;                // AED/ED base width (the paper's 64); CGAN hidden size
  double adv_weight = 0.1;       // w
  double cgan_l2_weight = 0.0;
  // AED / ED: weight of a std-matching term (per-channel std and velocity std of the output
  // against the targets'; core/src/gan_step.hpp moment_loss). 0 keeps the paper's losses.
  // Use it with dropout 0: in training, dropout noise supplies spread that inference lacks.
  double moment_weight = 0.0;
  double dropout = 0.4;          // AED / ED / CGAN dropout (the code's 0.4)
  // After the last epoch, before the bundle is written: scale each output channel's spread so
  // that its std on the validation frames (eval mode) equals the targets'. The channel's
  // pre-sigmoid activation u becomes ū + g·(u − ū) (ū its validation mean), folded into the
  // final convolution, so the bundle keeps the paper's network. g is found by bisection in
  // [1/8, 8]. Not part of training: it does not change the trajectory or the checkpoint, and
  // --resume of a finished run only recalibrates. Needs a validation split.
  bool calibrate_spread = false;
  std::string disc_head = "patch";
  std::uint64_t seed = 1;
  int threads = 1;               // LibTorch intra-op threads
  bool resume = false;           // continue from OUT/checkpoint
  std::string out_dir;           // the bundle directory
};

// Effective defaults filled in (learning rates, unroll, epochs from max_steps).
TrainOptions resolve_train_options(TrainOptions o, std::int64_t train_windows);

struct EpochStats {
  int epoch = 0;                 // 1-based
  std::int64_t step = 0;         // generator steps so far
  double loss_g = 0, loss_d = 0; // training means over the epoch's batches
  double mse_gaze = 0, mse_head = 0, mse_au = 0;            // training, normalised units
  double val_gaze = 0, val_head = 0, val_au = 0, val_mse = 0;  // validation (eval mode)
  double moment = 0;             // training mean of the std-matching term (0 when unweighted)
  // Validation, eval mode: per channel, the std of the output over the std of the targets
  // (all validation frames pooled); the smallest, the median and the largest of the 28.
  double val_std_ratio_min = 0, val_std_ratio_median = 0, val_std_ratio_max = 0;
  double seconds = 0;
};

struct TrainProgress {
  int epoch = 0, epochs = 0;
  std::int64_t batch_in_epoch = 0, batches_per_epoch = 0;
  double loss_g = 0, loss_d = 0;  // running means in this epoch
  double elapsed_s = 0, eta_s = 0;
};

struct TrainResult {
  std::vector<EpochStats> history;
  // The validation MSE of predicting the training targets' per-channel mean (the baseline a
  // model must beat), per group and in total (mean of the three groups).
  double baseline_gaze = 0, baseline_head = 0, baseline_au = 0, baseline_mse = 0;
  // TrainOptions::calibrate_spread, per channel (empty when not calibrated): the logit gain g,
  // and the validation output std / target std before and after (the after values measured by
  // running the calibrated network again). A channel whose targets are constant keeps g = 1
  // and reports ratio 0. gain_at_limit: channels whose g hit 1/8 or 8.
  std::vector<double> spread_gain, spread_ratio_before, spread_ratio_after;
  std::vector<int> gain_at_limit;
  std::string bundle_dir;
};

struct TrainCallbacks {
  std::function<void(const TrainProgress&)> on_batch;   // called every few batches
  std::function<void(const EpochStats&, const TrainResult&)> on_epoch;
  std::function<void(const std::string&)> on_message;   // resume notes, warnings
};

// Trains on `corpus` and writes the bundle to options.out_dir (manifest.json, generator.pt,
// discriminator.pt, selftest.json), with checkpoints in out_dir/checkpoint/.
TrainResult train(const Corpus& corpus, const TrainOptions& options, const TrainCallbacks& callbacks = {});

}  // namespace behave::core
