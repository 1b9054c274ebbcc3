// The files of `behave evaluate`'s report: report.json (every number), channels.csv, the SVG
// plots and index.html, which embeds the plots and the summary table so that the page opens
// from disk in any browser with no network and no external asset.
// Thread safety: no shared state; concurrent calls must write different directories.
#pragma once

#include <string>

#include "behave/core/evaluation.hpp"

namespace behave::tools {

// Writes everything into `dir` (created): the report, its per-channel table and plots, and the
// page. Conditions keep the order of report["conditions"]; the curves are of the first test file.
// Returns false with `error` naming the file that could not be written.
bool write_report(const std::string& dir, const core::evaluation::Result& result, std::string& error);

}  // namespace behave::tools
