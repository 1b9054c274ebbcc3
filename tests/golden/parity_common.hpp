// Runs the front end on a reference WAV through the real code path (file loader, extractor,
// CSV writer) and loads the written tables back, as the reference README prescribes.
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>

#include "behave/features/audio.hpp"
#include "behave/features/csv.hpp"
#include "behave/features/extractor.hpp"
#include "lld_compare.hpp"
#include "wav.hpp"

namespace behave::test {

struct Produced {
  Table lld, fps30;
  features::Features features;
};

inline Produced produce(const std::string& name) {
  static const std::string dir = temp_dir("parity");
  const auto audio = features::load_audio(data_path(name + ".wav"));
  Produced p;
  p.features = features::extract(audio);
  const std::string lld = dir + "/" + name + ".lld.csv", fps = dir + "/" + name + ".30fps.csv";
  std::FILE* f = std::fopen(lld.c_str(), "w");
  features::write_lld_csv(f, p.features.lld);
  std::fclose(f);
  f = std::fopen(fps.c_str(), "w");
  features::write_frames_csv(f, p.features.frames);
  std::fclose(f);
  p.lld = load_table(lld);
  p.fps30 = load_table(fps);
  return p;
}

inline Table reference(const std::string& name, bool lld) {
  return load_table(data_path(name + (lld ? ".lld.csv" : ".30fps.csv")));
}

}  // namespace behave::test
