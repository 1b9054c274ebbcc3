// Small SVG line plots (loss curves), written by hand: no plotting library needed for axes,
// ticks, a legend and a few polylines.
#pragma once

#include <string>
#include <vector>

namespace behave::tools {

struct Series {
  std::string name;
  std::string colour;  // CSS colour
  std::vector<double> x, y;
  bool dashed = false;
};

struct Panel {
  std::string title, x_label, y_label;
  std::vector<Series> series;
  bool log_y = false;
};

// Panels stacked vertically in one SVG file. Returns false if the file cannot be written.
bool write_svg_plot(const std::string& path, const std::vector<Panel>& panels);

}  // namespace behave::tools
