#include "behave/features/csv.hpp"

#include <cinttypes>

namespace behave::features {

namespace {
// 7 significant digits like openSMILE's CSV output; exact zeros print as "0". snprintf with
// "%g" follows the C locale, which the tool never changes.
void put_value(std::FILE* f, float v) {
  char b[32];
  const int n = std::snprintf(b, sizeof b, ",%.7g", static_cast<double>(v == 0.0f ? 0.0f : v));
  std::fwrite(b, 1, static_cast<std::size_t>(n), f);
}
}  // namespace

void write_lld_csv(std::FILE* f, const std::vector<LldRow>& rows) {
  std::fputs("frameTime", f);
  for (const auto& n : lld_names()) std::fprintf(f, ",%s", n.c_str());
  std::fputc('\n', f);
  for (const auto& r : rows) {
    std::fprintf(f, "%.6f", r.time_s());
    for (float v : r.v) put_value(f, v);
    std::fputc('\n', f);
  }
}

void write_frames_csv(std::FILE* f, const std::vector<FeatureFrame>& frames) {
  std::fputs("frame,time", f);
  for (const auto& n : feature_names()) std::fprintf(f, ",%s", n.c_str());
  std::fputc('\n', f);
  for (const auto& fr : frames) {
    std::fprintf(f, "%" PRIu64 ",%.6f", fr.index, fr.start_s());
    for (float v : fr.v) put_value(f, v);
    std::fputc('\n', f);
  }
}

}  // namespace behave::features
