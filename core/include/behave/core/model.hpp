// A trained model, loaded from its bundle: normalised 27 × T speech features in, 28 × T
// behaviour out (OpenFace units, or normalised). LibTorch stays behind a pimpl.
//
// Thread safety: a loaded Model is immutable; run() may be called from several threads at
// once (each call runs under its own inference guard and RNG).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "behave/core/manifest.hpp"

namespace behave::core {

// model.md §7 item 4: deterministic eval mode, or diversity on request.
enum class Stochastic { none, dropout, noise };

struct InferenceOptions {
  Stochastic stochastic = Stochastic::none;
  std::uint64_t seed = 0;  // with stochastic modes, the RNG is reseeded with (seed, window index)
};

class Model {
 public:
  // Loads and validates the bundle directory (model.md §8): the manifest, the weights file
  // and its sha256, every key and shape, finite float32 tensors, BatchNorm running_var > 0,
  // the parameter count, and selftest.json when present. Throws BundleError naming the file
  // and the field or key. Non-fatal findings (newer minor version) go to `warnings`.
  static Model load(const std::string& dir, std::vector<std::string>* warnings = nullptr);

  Model(Model&&) noexcept;
  Model& operator=(Model&&) noexcept;
  ~Model();

  const Manifest& manifest() const;
  const std::string& directory() const;
  int window_frames() const;

  // Raw features, frame-major (T × 27, as the extractor emits them), to the normalised,
  // channel-major layout the network reads (27 × T).
  void normalise_inputs(const float* raw_frames, int frames, float* out_channel_major) const;
  // Normalised outputs (28 × T) to OpenFace units in place: y = min + y'·(max − min).
  void denormalise_outputs(float* channel_major, int frames) const;

  // x: batch × 27 × frames, normalised. out: batch × 28 × frames, normalised (0, 1).
  // window_index (batch values, optional) seeds the stochastic modes per window.
  void run_normalised(const float* x, int batch, int frames, float* out, const InferenceOptions& opt = {},
                      const std::uint64_t* window_index = nullptr) const;
  // The same, denormalised to OpenFace units.
  void run(const float* x, int batch, int frames, float* out, const InferenceOptions& opt = {},
           const std::uint64_t* window_index = nullptr) const;

  struct Impl;

 private:
  explicit Model(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::core
