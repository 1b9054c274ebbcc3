// The commands of `behave`, by the half of the program that runs them. `behave` itself (behave.cpp)
// links no LibTorch: it runs the commands that need no network (features, rules, --version,
// --help) and hands the others to behave-torch (behave_torch.cpp, the whole tool), so that a
// corpus-scale run of `behave features` does not pay LibTorch's start-up (0.5 s, 160 MB) per file.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace behave::tools {

inline constexpr const char* kTrainDescription =
    "Train a model bundle on a corpus: a directory of NAME.wav + NAME.csv pairs, the CSV being OpenFace 2.x "
    "FeatureExtraction output (optional corpus.json: name, speakers, split).";
inline constexpr const char* kGenerateDescription =
    "Generate facial behaviour (AUs, head rotation, gaze) for a whole recording with a trained "
    "bundle: sliding 120-frame windows, stitched, denormalised and post-processed.";
inline constexpr const char* kEvaluateDescription =
    "Compare generated behaviour with real behaviour (evaluation.md): KDE log-likelihood, PCA, FGD, acceleration and jerk, "
    "velocity-histogram Hellinger distance, beat alignment, CCC/RMSE, blink and AU statistics, diversity; under the control "
    "conditions GT, GT-mismatched and mean pose beside each generated set. Writes report.json, channels.csv, SVG plots and "
    "index.html.";
inline constexpr const char* kModelDescription = "Inspect model bundles";

// The commands behave-torch runs (LibTorch: the networks, training, FGD).
inline constexpr const char* kTorchCommands[] = {"train", "generate", "evaluate", "model"};

inline constexpr const char* kToolDescription =
    "behave: speech-driven facial behaviour (AUs, head rotation, gaze) for virtual agents";
// One subcommand required, --version, the footer: both halves' top level.
void setup_app(CLI::App& app);
// Parses and runs: CLI11's help and version (0), usage errors (2), a command's failure (1), else
// `exit_code` as the command set it.
int run(CLI::App& app, int argc, char** argv, const int& exit_code);

// "behave 0.1.0 (git …), feature extractor … (FFT: …)": both halves print the same.
std::string version_string();

}  // namespace behave::tools
