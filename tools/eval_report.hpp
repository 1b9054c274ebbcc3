// The files of `behave evaluate`'s report: report.json (every number), channels.csv, the SVG
// plots and index.html, which embeds the plots and the summary table so that the page opens
// from disk in any browser with no network and no external asset.
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/metrics.hpp"

namespace behave::tools {

// What each condition contributes to the plots.
struct PlotData {
  std::vector<std::array<double, 2>> pca_real, pca_gen;  // ≤ 1000 points each
  std::array<double, 2> pca_explained{};
  std::array<core::metrics::HistogramPair, 3> velocity;  // gaze, head, au
  std::vector<double> blink_durations;
  core::metrics::ChannelValues ccc{}, rmse{}, std_ratio{};
  std::vector<double> cooccurrence;
};

// One condition's output on the first test file, for the curves.
struct CurveSet {
  std::string name;
  core::metrics::Sequence seq;
};

// Writes everything into `dir` (created). Conditions keep the order of report["conditions"].
// Returns false with `error` naming the file that could not be written.
bool write_report(const std::string& dir, const nlohmann::json& report, const std::map<std::string, PlotData>& plots,
                  const std::vector<CurveSet>& curves, const std::string& curve_file, std::string& error);

}  // namespace behave::tools
