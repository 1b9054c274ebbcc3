#include "svg_plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace behave::tools {

namespace {

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else o += c;
  }
  return o;
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

// "Nice" tick positions covering [lo, hi].
std::vector<double> ticks(double lo, double hi, int want = 5) {
  std::vector<double> t;
  if (!(hi > lo)) return {lo};
  const double raw = (hi - lo) / want;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) { step = m * mag; break; }
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-12 * step; v += step) t.push_back(std::abs(v) < 1e-15 ? 0.0 : v);
  return t;
}

}  // namespace

std::string svg_plot(const std::vector<Panel>& panels, double W, double H) {
  const double ml = 70, mr = 180, mt = 30, mb = 45;
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H * panels.size()
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  for (std::size_t p = 0; p < panels.size(); ++p) {
    const Panel& pa = panels[p];
    const double oy = H * p;
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    auto ty = [&](double v) { return pa.log_y ? std::log10(std::max(v, 1e-12)) : v; };
    for (const auto& se : pa.series)
      for (std::size_t i = 0; i < se.x.size(); ++i) {
        if (se.style == Series::Style::steps) {  // edges: x has one more value than y
          if (i + 1 < se.x.size()) {
            y0 = std::min(y0, ty(se.y[i]));
            y1 = std::max(y1, ty(se.y[i]));
          }
          x0 = std::min(x0, se.x[i]);
          x1 = std::max(x1, se.x[i]);
          continue;
        }
        if (i >= se.y.size() || !std::isfinite(se.y[i]) || !std::isfinite(se.x[i])) continue;
        x0 = std::min(x0, se.x[i]);
        x1 = std::max(x1, se.x[i]);
        y0 = std::min(y0, ty(se.y[i]));
        y1 = std::max(y1, ty(se.y[i]));
      }
    if (x0 > x1) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
    if (x1 == x0) x1 = x0 + 1;
    if (y1 == y0) { y1 = y0 + 1; }
    const double pad = 0.05 * (y1 - y0);
    y0 -= pad;
    y1 += pad;
    const double pw = W - ml - mr, ph = H - mt - mb;
    auto X = [&](double v) { return ml + (v - x0) / (x1 - x0) * pw; };
    auto Y = [&](double v) { return oy + mt + (1.0 - (ty(v) - y0) / (y1 - y0)) * ph; };
    auto Yt = [&](double tv) { return oy + mt + (1.0 - (tv - y0) / (y1 - y0)) * ph; };
    s << "<text x=\"" << ml << "\" y=\"" << oy + 18 << "\" font-size=\"14\" font-weight=\"bold\">" << esc(pa.title) << "</text>\n";
    s << "<rect x=\"" << ml << "\" y=\"" << oy + mt << "\" width=\"" << pw << "\" height=\"" << ph
      << "\" fill=\"none\" stroke=\"#444\"/>\n";
    for (double t : ticks(x0, x1)) {
      s << "<line x1=\"" << X(t) << "\" x2=\"" << X(t) << "\" y1=\"" << oy + mt << "\" y2=\"" << oy + mt + ph
        << "\" stroke=\"#eee\"/><text x=\"" << X(t) << "\" y=\"" << oy + mt + ph + 15 << "\" text-anchor=\"middle\">" << num(t)
        << "</text>\n";
    }
    std::vector<double> yt;
    if (pa.log_y) {  // 1, 2, 5 × 10^k inside the range (in log10 units)
      for (int e = static_cast<int>(std::floor(y0)); e <= static_cast<int>(std::ceil(y1)); ++e)
        for (double m : {1.0, 2.0, 5.0}) {
          const double l = e + std::log10(m);
          if (l >= y0 && l <= y1) yt.push_back(l);
        }
    } else {
      yt = ticks(y0, y1);
    }
    for (double t : yt) {
      const std::string label = pa.log_y ? num(std::pow(10.0, t)) : num(t);
      s << "<line x1=\"" << ml << "\" x2=\"" << ml + pw << "\" y1=\"" << Yt(t) << "\" y2=\"" << Yt(t)
        << "\" stroke=\"#eee\"/><text x=\"" << ml - 5 << "\" y=\"" << Yt(t) + 4 << "\" text-anchor=\"end\">" << label
        << "</text>\n";
    }
    s << "<text x=\"" << ml + pw / 2 << "\" y=\"" << oy + H - 8 << "\" text-anchor=\"middle\">" << esc(pa.x_label) << "</text>\n";
    s << "<text transform=\"translate(14," << oy + mt + ph / 2 << ") rotate(-90)\" text-anchor=\"middle\">" << esc(pa.y_label)
      << "</text>\n";
    for (std::size_t k = 0; k < pa.series.size(); ++k) {
      const Series& se = pa.series[k];
      const std::string op = se.opacity < 1.0 ? " opacity=\"" + num(se.opacity) + "\"" : "";
      if (se.style == Series::Style::points) {
        s << "<g fill=\"" << se.colour << "\"" << op << ">";
        for (std::size_t i = 0; i < se.x.size() && i < se.y.size(); ++i)
          if (std::isfinite(se.x[i]) && std::isfinite(se.y[i]))
            s << "<circle cx=\"" << num(X(se.x[i])) << "\" cy=\"" << num(Y(se.y[i])) << "\" r=\"1.8\"/>";
        s << "</g>\n";
      } else {
        s << "<polyline fill=\"none\" stroke=\"" << se.colour << "\" stroke-width=\"2\"" << op
          << (se.dashed ? " stroke-dasharray=\"6,4\"" : "") << " points=\"";
        if (se.style == Series::Style::steps) {
          for (std::size_t i = 0; i + 1 < se.x.size() && i < se.y.size(); ++i)
            s << X(se.x[i]) << "," << Y(se.y[i]) << " " << X(se.x[i + 1]) << "," << Y(se.y[i]) << " ";
        } else {
          for (std::size_t i = 0; i < se.x.size(); ++i)
            if (std::isfinite(se.y[i])) s << X(se.x[i]) << "," << Y(se.y[i]) << " ";
        }
        s << "\"/>\n";
        if (se.x.size() == 1)
          s << "<circle cx=\"" << X(se.x[0]) << "\" cy=\"" << Y(se.y[0]) << "\" r=\"3\" fill=\"" << se.colour << "\"/>\n";
      }
      const double ly = oy + mt + 12 + 18.0 * k;
      s << "<line x1=\"" << ml + pw + 12 << "\" x2=\"" << ml + pw + 36 << "\" y1=\"" << ly << "\" y2=\"" << ly << "\" stroke=\""
        << se.colour << "\" stroke-width=\"2\"" << (se.dashed ? " stroke-dasharray=\"6,4\"" : "") << "/><text x=\""
        << ml + pw + 42 << "\" y=\"" << ly + 4 << "\">" << esc(se.name) << "</text>\n";
    }
  }
  s << "</svg>\n";
  return s.str();
}

bool write_svg_plot(const std::string& path, const std::vector<Panel>& panels, double width, double panel_height) {
  std::ofstream f(path);
  f << svg_plot(panels, width, panel_height);
  return static_cast<bool>(f);
}

}  // namespace behave::tools
