// The model bundle's manifest (model.md §8): a directory NAME.behave/ with manifest.json,
// generator.pt (LibTorch archive of named parameters and buffers), optionally
// discriminator.pt and selftest.json. This header reads and writes the manifest and checks
// everything that needs no LibTorch; core/model.hpp loads the weights.
// Thread safety: plain values and reentrant functions.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/architecture.hpp"

namespace behave::core {

inline constexpr int kBundleFormatMajor = 1;
inline constexpr int kBundleFormatMinor = 0;

// Every problem with a bundle: the message names the file and the field or key,
// e.g. "x.behave/manifest.json: inputs[5].max is NaN".
class BundleError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ChannelInfo {
  std::string name;
  std::string group;  // outputs only: gaze | head | au
  std::string unit;   // outputs only
  double min = 0.0, max = 1.0;
};

struct ExtractorInfo {
  std::string name;
  std::string version;
  int rate_hz = 16000;
  std::string delta_method = "regression";
  int delta_w = 2;
  std::vector<double> silence_features;  // 27 raw values
};

struct WeightsInfo {
  std::string file = "generator.pt";
  std::string sha256;
  std::int64_t parameter_count = 0;
};

struct Manifest {
  int format_major = kBundleFormatMajor, format_minor = kBundleFormatMinor;
  Architecture architecture;
  int window_frames = 120, fps = 30, train_hop_frames = 9;
  std::vector<ChannelInfo> inputs;   // 27, in feature order
  std::vector<ChannelInfo> outputs;  // 28, in OpenFace order
  ExtractorInfo feature_extractor;
  nlohmann::json training = nlohmann::json::object();  // corpus, losses, optimiser, … (trainer's record)
  WeightsInfo weights;
  std::string created, git_revision, libtorch_version;
  bool git_dirty = false;
  std::string name;  // short model id for logs and hello messages, e.g. "aed-w64@3f2a9c1e"

  nlohmann::json to_json() const;
};

// Parses and validates manifest.json of the bundle directory `dir` (fields present and
// typed, known major version, known and consistent architecture, the running extractor's
// input names and version, 55 finite ranges with max ≥ min). A newer minor version is
// reported in `warnings`.
Manifest read_manifest(const std::string& dir, std::vector<std::string>* warnings = nullptr);
void write_manifest(const std::string& dir, const Manifest& m);
// The same checks on manifest.json's text; errors name `file`.
Manifest parse_manifest_text(const std::string& text, const std::string& file, std::vector<std::string>* warnings = nullptr);

// selftest.json (model.md §8): the generator's output for the fixed self-test input, 28 × frames
// values, frames = the manifest's window_frames. Throws BundleError naming `file` and the field.
struct SelfTest {
  int frames = 0;
  std::vector<double> output;  // 28 × frames, channel-major as the generator writes them
};
SelfTest parse_selftest(const std::string& text, const std::string& file, int window_frames);

// A manifest for a new model: channel names from features/ and channels.hpp, the running
// extractor, provenance (date, git revision, LibTorch version filled by the caller).
Manifest new_manifest(const Architecture& a);

// Hex SHA-256 of a bundle file (hash.hpp's sha256_file; throws BundleError naming the file if
// it cannot be read).
std::string bundle_file_sha256(const std::string& path);

}  // namespace behave::core
