// Test helpers: synthetic signals and WAV files written with libsndfile.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace behave::test {

// Directory of the reference data (tests/data), from the build.
std::string data_dir();
std::string data_path(const std::string& name);
// A fresh, empty directory under the system temp dir, removed by the caller or at exit.
std::string temp_dir(const std::string& tag);

// Harmonic tone: partials k·f0 (k ≥ 1, below 7.8 kHz) with amplitude 1/k, zero phase, scaled
// to `peak`, with 20 ms raised-cosine fades (like the reference synth_tone150.wav).
std::vector<float> harmonic_tone(double f0_hz, double seconds, double peak = 0.5, int rate = 16000);
std::vector<float> white_noise(double seconds, double rms, std::uint32_t seed, int rate = 16000);
std::vector<float> sine(double f_hz, double seconds, double amplitude, int rate = 16000);

// Writes interleaved samples (channels × frames) with the given libsndfile format.
void write_audio(const std::string& path, const std::vector<float>& interleaved, int rate, int channels,
                 int sf_format);
// Reads a 16 kHz mono 16-bit reference WAV as q/32767.
std::vector<float> read_reference_wav(const std::string& path);

}  // namespace behave::test
