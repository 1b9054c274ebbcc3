// Small SVG plots (loss curves, evaluation reports), written by hand: no plotting library needed
// for axes, ticks, a legend, polylines, scatter points and histogram steps.
#pragma once

#include <string>
#include <vector>

namespace behave::tools {

struct Series {
  std::string name;
  std::string colour;  // CSS colour
  std::vector<double> x, y;
  bool dashed = false;
  enum class Style { line, points, steps } style = Style::line;  // steps: x are bin edges (size y + 1)
  double opacity = 1.0;
};

struct Panel {
  std::string title, x_label, y_label;
  std::vector<Series> series;
  bool log_y = false;
};

// Panels stacked vertically in one SVG document of the given size per panel.
std::string svg_plot(const std::vector<Panel>& panels, double width = 760, double panel_height = 300);
// The same written to a file. Returns false if the file cannot be written.
bool write_svg_plot(const std::string& path, const std::vector<Panel>& panels, double width = 760,
                    double panel_height = 300);

}  // namespace behave::tools
