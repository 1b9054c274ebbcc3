#include "synth_corpus.hpp"

#include <sndfile.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <vector>

#include "behave/features/extractor.hpp"
#include "wav.hpp"

namespace behave::test {

namespace {

std::vector<float> synth_speech(double seconds, std::mt19937& gen) {
  const int rate = 16000;
  std::vector<float> x(static_cast<std::size_t>(seconds * rate), 0.0f);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::size_t pos = static_cast<std::size_t>(0.2 * rate);
  double phase = 0;
  while (pos < x.size()) {
    const double dur = 0.08 + 0.3 * u(gen);
    const double f0a = 90 + 160 * u(gen), f0b = f0a * (0.8 + 0.4 * u(gen));
    const double amp = 0.05 + 0.4 * u(gen);
    const auto n = static_cast<std::size_t>(dur * rate);
    for (std::size_t i = 0; i < n && pos + i < x.size(); ++i) {
      const double t = double(i) / n;
      const double f0 = f0a + (f0b - f0a) * t;
      phase += 2 * M_PI * f0 / rate;
      double v = 0;
      for (int k = 1; k * f0 < 4000; ++k) v += std::sin(k * phase) / k;
      const double env = std::sin(M_PI * t);
      x[pos + i] = static_cast<float>(amp * env * v * 0.4);
    }
    pos += n;
    if (u(gen) < 0.3) pos += static_cast<std::size_t>((0.15 + 0.5 * u(gen)) * rate);  // a pause
  }
  return x;
}

double clamp(double v, double lo, double hi) { return std::max(lo, std::min(hi, v)); }

}  // namespace

void write_synth_corpus(const std::string& dir, const SynthCorpusSpec& spec) {
  std::filesystem::create_directories(dir);
  std::mt19937 gen(spec.seed);
  for (int f = 0; f < spec.files; ++f) {
    const std::string name = "utt" + std::to_string(f);
    const auto x = synth_speech(spec.seconds, gen);
    write_audio(dir + "/" + name + ".wav", x, 16000, 1, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
    // The features the trainer will compute from the same file (16-bit round trip included).
    std::vector<float> q(x.size());
    for (std::size_t i = 0; i < x.size(); ++i)
      q[i] = static_cast<float>(std::lrint(std::clamp(x[i], -1.0f, 1.0f) * 32767.0f)) / 32767.0f;
    const auto feats = features::extract(q);
    std::FILE* csv = std::fopen((dir + "/" + name + ".csv").c_str(), "w");
    std::fputs("frame, face_id, timestamp, confidence, success, gaze_0_x, gaze_0_y, gaze_0_z, gaze_1_x, gaze_1_y, gaze_1_z, "
               "gaze_angle_x, gaze_angle_y, pose_Tx, pose_Ty, pose_Tz, pose_Rx, pose_Ry, pose_Rz, AU01_r, AU02_r, AU04_r, "
               "AU05_r, AU06_r, AU07_r, AU09_r, AU10_r, AU12_r, AU14_r, AU15_r, AU17_r, AU20_r, AU23_r, AU25_r, AU26_r, "
               "AU45_r, AU28_c\n",
               csv);
    for (const auto& fr : feats.frames) {
      const auto& v = fr.v;
      const double loud = v[0], st = v[1], dloud = v[9], mf1 = v[5], mf2 = v[6];
      const double ax = 0.15 * std::tanh(mf2 / 15.0), ay = 0.1 * std::tanh((st - 20.0) / 10.0);
      const double gx = std::sin(ax), gy = std::sin(ay), gz = -std::sqrt(std::max(0.0, 1 - gx * gx - gy * gy));
      const double rx = 0.2 * std::tanh(dloud * 3.0), ry = 0.15 * std::tanh(mf1 / 30.0), rz = 0.05 * std::tanh(st / 30.0);
      double au[17];
      au[0] = clamp((st - 18.0) / 4.0, 0, 5);        // AU01 with pitch
      au[1] = clamp((st - 20.0) / 5.0, 0, 5);        // AU02
      au[2] = clamp(1.0 - loud, 0, 5);               // AU04 when quiet
      au[3] = 0.3;
      au[4] = clamp(loud * 0.8, 0, 5);
      au[5] = 0.5;
      au[6] = 0.1;
      au[7] = clamp(mf1 / 20.0, 0, 5);
      au[8] = clamp(loud * 1.5, 0, 5);               // AU12
      au[9] = 0.4;
      au[10] = 0.2;
      au[11] = clamp(-mf2 / 10.0, 0, 5);
      au[12] = 0.1;
      au[13] = 0.2;
      au[14] = clamp(loud * 2.5, 0, 5);              // AU25 with the loudness envelope
      au[15] = clamp(loud * 1.8 + dloud, 0, 5);      // AU26
      au[16] = loud < 0.05 ? 3.0 : 0.0;              // AU45 in pauses
      std::fprintf(csv, "%llu, 0, %.3f, 0.98, 1, %.6f, %.6f, %.6f, %.6f, %.6f, %.6f, %.3f, %.3f, 0.0, 0.0, 0.0, %.3f, %.3f, %.3f",
                   static_cast<unsigned long long>(fr.index + 1), fr.index / 30.0, gx, gy, gz, gx, gy, gz, ax, ay, rx, ry,
                   rz);
      for (double a : au) std::fprintf(csv, ", %.2f", a);
      std::fputs(", 0\n", csv);
    }
    std::fclose(csv);
  }
}

}  // namespace behave::test
