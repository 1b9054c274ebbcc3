// Writing and reading the LibTorch side of a bundle (model.md §8). Internal to core/.
#pragma once

#include <memory>
#include <string>

#include "behave/core/manifest.hpp"
#include "nets.hpp"

namespace behave::core {

// Writes generator.pt (named parameters and buffers), optionally discriminator.pt, a
// selftest.json (a seeded window and the generator's eval output for it), and the manifest
// with the weights' sha256 and parameter count filled in. The generator is left in the mode
// it had.
void save_bundle(const std::string& dir, Manifest manifest, nets::Generator& g, nets::Discriminator* d);

// Builds the manifest's generator and loads the weights into it, validating every key,
// shape, dtype and value (model.md §8); then checks selftest.json if present.
std::shared_ptr<nets::Generator> load_generator(const std::string& dir, const Manifest& m);

// Copies named parameters and buffers of `m` from the archive at `path` (for checkpoints),
// with the same validation; `what` names the file in errors.
void load_module_weights(torch::nn::Module& m, const std::string& path);
void save_module_weights(const torch::nn::Module& m, const std::string& path);

}  // namespace behave::core
