#include "features_cmd.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <memory>
#include <string>

#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "behave/features/csv.hpp"
#include "batch.hpp"

namespace behave::tools {

namespace {

struct FeaturesArgs {
  std::vector<std::string> inputs;
  std::string output;
  BatchOptions batch{"features"};
  bool lld = false;
  bool summary = false;
  bool quiet = false;
  int viterbi_buffer = 40;
};

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

void print_summary(std::FILE* out, const FeaturesArgs& a, const std::string& input, const std::string& output,
                   const features::AudioInfo& info, const features::Features& f, const features::Extractor& ex,
                   double seconds) {
  std::vector<double> voiced_st;
  for (const auto& r : f.lld)
    if (r.v[1] > 0.0f) voiced_st.push_back(r.v[1]);
  const double med_st = median(voiced_st);
  double loud_sum = 0.0, loud_max = 0.0;
  for (const auto& r : f.lld) {
    loud_sum += r.v[0];
    loud_max = std::max(loud_max, double(r.v[0]));
  }
  std::fprintf(out, "behave features: %s\n", input.c_str());
  std::fprintf(out, "  input       %s, %d Hz, %d channel%s, %.2f s%s\n", info.format.c_str(), info.sample_rate,
               info.channels, info.channels == 1 ? "" : "s", info.duration_s(),
               info.sample_rate != features::kSampleRateHz || info.channels != 1
                   ? " (downmixed/resampled to 16 kHz mono)" : "");
  const std::string dest = output.empty() ? "stdout" : output;
  if (a.lld)
    std::fprintf(out, "  output      %zu rows at 100 Hz x %d descriptors -> %s\n", f.lld.size(), features::kNumLld,
                 dest.c_str());
  else
    std::fprintf(out, "  output      %zu frames at %d fps x %d features -> %s\n", f.frames.size(), features::kFps,
                 features::kNumFeatures, dest.c_str());
  if (!f.lld.empty()) {
    std::fprintf(out, "  voiced      %.1f %% of 100 Hz rows", 100.0 * voiced_st.size() / f.lld.size());
    if (!voiced_st.empty())
      std::fprintf(out, ", median F0 %.1f Hz (%.2f ST re 27.5 Hz)", 27.5 * std::pow(2.0, med_st / 12.0), med_st);
    std::fprintf(out, "\n  loudness    mean %.3f, max %.3f\n", loud_sum / f.lld.size(), loud_max);
  }
  std::fprintf(out, "  look-ahead  %.0f ms typical, %.0f ms worst case, after the end of each frame\n",
               ex.total_lookahead_ms(false), ex.total_lookahead_ms(true));
  std::fprintf(out, "  time        %.3f s (%.0fx real time)\n", seconds,
               seconds > 0 ? info.duration_s() / seconds : 0.0);
}

// One file; `batch`: one of several (no summary, no progress of its own). `audio_s`: its duration.
int run_features(const FeaturesArgs& a, const std::string& input, const std::string& output, bool batch, double& audio_s) {
  features::AudioInfo info;
  std::vector<float> audio;
  try {
    audio = features::load_audio(input, &info);
  } catch (const features::AudioError& e) {
    std::fprintf(stderr, "behave features: %s\n", e.what());
    return 1;
  }
  if (audio.size() < 960 + 2 * 160) {
    std::fprintf(stderr, "behave features: %s: too short: %.3f s of audio; at least 0.08 s is needed for one frame\n",
                 input.c_str(), info.duration_s());
    return 1;
  }
  audio_s = info.duration_s();

  features::ExtractorOptions opt;
  opt.keep_lld = a.lld || (!batch && (a.summary || !output.empty()));  // the summary reads the LLDs
  opt.viterbi_buffer_frames = a.viterbi_buffer;
  features::Extractor ex(opt);
  features::Features f;
  const bool progress = !batch && !a.quiet && isatty(STDERR_FILENO) && info.duration_s() > 120.0;
  const auto t0 = std::chrono::steady_clock::now();
  constexpr std::size_t kChunk = 16000 * 10;
  for (std::size_t pos = 0; pos < audio.size(); pos += kChunk) {
    ex.accept(audio.data() + pos, std::min(kChunk, audio.size() - pos));
    if (progress)
      std::fprintf(stderr, "\rbehave features: %5.1f %% (%.0f of %.0f s)", 100.0 * pos / audio.size(),
                   pos / 16000.0, audio.size() / 16000.0);
  }
  ex.finish();
  if (progress) std::fprintf(stderr, "\r%60s\r", "");
  ex.pull_lld(f.lld);
  ex.pull(f.frames);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::FILE* out = stdout;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(nullptr, &std::fclose);
  if (!output.empty()) {
    file.reset(std::fopen(output.c_str(), "w"));
    if (!file) {
      std::fprintf(stderr, "behave features: %s: cannot write: %s\n", output.c_str(), std::strerror(errno));
      return 1;
    }
    out = file.get();
  }
  if (a.lld)
    features::write_lld_csv(out, f.lld);
  else
    features::write_frames_csv(out, f.frames);
  if (std::fflush(out) != 0 || std::ferror(out)) {
    std::fprintf(stderr, "behave features: %s: write failed: %s\n", output.empty() ? "stdout" : output.c_str(),
                 std::strerror(errno));
    return 1;
  }
  if (file && std::fclose(file.release()) != 0) {
    std::fprintf(stderr, "behave features: %s: write failed: %s\n", output.c_str(), std::strerror(errno));
    return 1;
  }
  if (!batch && !a.quiet && (a.summary || !output.empty()))
    print_summary(output.empty() ? stderr : stdout, a, input, output, info, f, ex, secs);
  return 0;
}

int run_features_all(const FeaturesArgs& a) {
  BatchOptions o = a.batch;
  o.quiet = a.quiet;
  return run_inputs(a.inputs, a.output, a.lld ? ".lld.csv" : ".features.csv", o,
                    [&](const BatchItem& it, std::size_t, bool batch, double& audio_s) {
                      return run_features(a, it.input, it.output, batch, audio_s) == 0;
                    });
}

}  // namespace

void add_features_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<FeaturesArgs>();
  CLI::App* cmd = app.add_subcommand(
      "features",
      "Compute the speech features of an audio file as CSV: by default the 27-feature vector the model reads, at "
      "30 fps (9 eGeMAPSv02 descriptors, their causal deltas and delta-deltas); with --lld the 9 descriptors at "
      "100 Hz under openSMILE's column names.");
  cmd->add_option("IN", args->inputs,
                  "Audio files (WAV, FLAC, Ogg, ...; any rate and channel count) or directories of them")
      ->required();
  cmd->add_option("-o,--output", args->output,
                  "Write the CSV here (default: standard output); with several inputs or a directory, the output "
                  "directory: NAME.features.csv (NAME.lld.csv with --lld) for each NAME.wav");
  add_batch_options(cmd, args->batch);
  cmd->add_flag("--lld", args->lld, "Write the 100 Hz descriptor table instead of the 30 fps feature table");
  cmd->add_flag("--summary", args->summary, "Print a summary on standard error (printed on standard output when -o is given)");
  cmd->add_flag("-q,--quiet", args->quiet, "No summary, no progress");
  cmd->add_option("--viterbi-buffer", args->viterbi_buffer,
                  "F0 Viterbi buffer in 10 ms frames; bounds the worst-case look-ahead (40 = openSMILE, parity)")
      ->check(CLI::Range(1, 1000))
      ->default_val(40);
  cmd->footer(
      "Example:\n  behave features speech.wav -o speech.features.csv\n  behave features speech.wav --lld -o "
      "speech.lld.csv\n  behave features corpus/wav -o corpus/features --threads 2 --keep-going\n\nExit status: 0 on "
      "success, 1 when an input cannot be used (the message names the file and the problem), 2 on a usage error.");
  cmd->callback([args, &exit_code] { exit_code = run_features_all(*args); });
}

}  // namespace behave::tools
