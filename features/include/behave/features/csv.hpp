// CSV writing of feature tables: comma-separated, '.' decimal (C locale), one header line.
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "behave/features/extractor.hpp"

namespace behave::features {

// 100 Hz table: frameTime and the 9 descriptors under openSMILE's names.
void write_lld_csv(std::FILE* f, const std::vector<LldRow>& rows);
// 30 fps table: frame, time, then the 27 feature names.
void write_frames_csv(std::FILE* f, const std::vector<FeatureFrame>& frames);

}  // namespace behave::features
