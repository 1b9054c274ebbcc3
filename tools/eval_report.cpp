#include "eval_report.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "behave/core/channels.hpp"
#include "svg_plot.hpp"

namespace behave::tools {

namespace {

namespace fs = std::filesystem;
using core::evaluation::CurveSet;
using core::evaluation::PlotData;
using nlohmann::json;

const char* const kPalette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf"};
const char* colour(std::size_t i) { return kPalette[i % (sizeof kPalette / sizeof *kPalette)]; }

std::string esc(const std::string& s) {
  std::string o;
  for (const char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

// A JSON path's value formatted for the table, "n/a" when missing or null.
std::string cell(const json& root, const std::vector<std::string>& path, int decimals) {
  const json* v = &root;
  for (const auto& k : path) {
    if (!v->is_object() || !v->contains(k)) return "n/a";
    v = &(*v)[k];
  }
  if (v->is_number()) {
    char b[48];
    std::snprintf(b, sizeof b, "%.*f", decimals, v->get<double>());
    return b;
  }
  return "n/a";
}

struct Row {
  std::string label, help;
  std::vector<std::string> path;
  int decimals;
};

const std::vector<Row>& summary_rows() {
  static const std::vector<Row> rows = {
      {"KDE forward, raw (mean log p of real B under the condition)", "§3.1 coverage; higher is better", {"kde", "raw", "forward", "mean"}, 2},
      {"KDE reverse, raw", "§3.1 precision; higher is better", {"kde", "raw", "reverse", "mean"}, 2},
      {"KDE forward, normalised", "§3.1, the project's comparison units", {"kde", "normalised", "forward", "mean"}, 2},
      {"KDE reverse, normalised", "§3.1", {"kde", "normalised", "reverse", "mean"}, 2},
      {"PCA shift", "§3.2, 0 = same centre", {"pca", "shift"}, 3},
      {"PCA spread", "§3.2, 1 = same spread", {"pca", "spread"}, 3},
      {"FGD", "§4.1, lower is better", {"fgd", "value"}, 3},
      {"acceleration / GT, head", "§4.2, 1 = human dynamics", {"dynamics", "groups", "head", "acc_ratio_to_gt"}, 3},
      {"acceleration / GT, AU", "§4.2", {"dynamics", "groups", "au", "acc_ratio_to_gt"}, 3},
      {"acceleration / GT, gaze", "§4.2", {"dynamics", "groups", "gaze", "acc_ratio_to_gt"}, 3},
      {"jerk / GT, head", "§4.2", {"dynamics", "groups", "head", "jerk_ratio_to_gt"}, 3},
      {"velocity Hellinger, head", "§4.3, 0 = same speed distribution", {"velocity_hellinger", "head", "hellinger"}, 3},
      {"velocity Hellinger, AU", "§4.3", {"velocity_hellinger", "au", "hellinger"}, 3},
      {"velocity Hellinger, gaze", "§4.3", {"velocity_hellinger", "gaze", "hellinger"}, 3},
      {"beat alignment, head (over motion beats)", "§4.4, between GT-mismatched (chance) and GT", {"beat_alignment", "head", "over_motion_beats"}, 3},
      {"beat alignment, head (over audio beats)", "§4.4", {"beat_alignment", "head", "over_audio_beats"}, 3},
      {"beat alignment, eyebrows (over motion beats)", "§4.4", {"beat_alignment", "eyebrows", "over_motion_beats"}, 3},
      {"mean CCC over 28 channels", "§4.5 against the paired real frames", {"agreement", "mean_ccc"}, 3},
      {"CCC, head", "§4.5", {"agreement", "groups", "head", "ccc"}, 3},
      {"CCC, AU", "§4.5", {"agreement", "groups", "au", "ccc"}, 3},
      {"RMSE, head (rad)", "§4.5", {"agreement", "groups", "head", "rmse"}, 4},
      {"RMSE, AU", "§4.5", {"agreement", "groups", "au", "rmse"}, 3},
      {"blinks per minute", "§4.6, AU45_r > 1.0", {"blinks", "all_runs", "rate_per_min"}, 1},
      {"blink duration median (s)", "§4.6", {"blinks", "all_runs", "durations_s", "median"}, 3},
      {"W1 blink durations to real (s)", "§4.6", {"blinks", "w1_durations_to_real"}, 3},
      {"AU co-occurrence distance to real", "§4.7, Frobenius", {"au_activation", "cooccurrence_distance_to_real"}, 3},
      {"diversity across inputs", "§4.8, normalised L1 per element", {"diversity", "across_inputs"}, 4},
      {"L1div", "§4.8", {"diversity", "l1div"}, 4},
  };
  return rows;
}

std::vector<std::string> condition_names(const json& report) {
  std::vector<std::string> n;
  for (const auto& c : report["conditions"]) n.push_back(c["name"].get<std::string>());
  return n;
}

// One panel per condition (GT-mismatched has GT's frames by construction and is left out).
std::vector<Panel> pca_panels(const json& report, const std::map<std::string, PlotData>& plots) {
  std::vector<Panel> panels;
  std::size_t i = 0;
  for (const auto& name : condition_names(report)) {
    const auto it = plots.find(name);
    ++i;
    if (it == plots.end() || name == "GT-mismatched") continue;
    const PlotData& p = it->second;
    Panel pa;
    char t[160];
    std::snprintf(t, sizeof t, "%s (A half) over real B; explained %.0f %% + %.0f %%", name.c_str(), 100 * p.pca_explained[0],
                  100 * p.pca_explained[1]);
    pa.title = t;
    pa.x_label = "PC 1";
    pa.y_label = "PC 2";
    Series r{"real B", "#555", {}, {}, false, Series::Style::points, 0.35};
    for (const auto& v : p.pca_real) {
      r.x.push_back(v[0]);
      r.y.push_back(v[1]);
    }
    Series g{name, colour(i - 1), {}, {}, false, Series::Style::points, 0.45};
    for (const auto& v : p.pca_gen) {
      g.x.push_back(v[0]);
      g.y.push_back(v[1]);
    }
    pa.series = {r, g};
    panels.push_back(pa);
  }
  return panels;
}

std::string curves_svg(const std::vector<CurveSet>& curves, const std::string& file) {
  static const char* const kShown[] = {"AU01_r", "AU12_r", "AU25_r", "AU45_r", "pose_Rx", "pose_Ry", "gaze_angle_x", "gaze_angle_y"};
  std::vector<Panel> panels;
  for (const char* ch : kShown) {
    const auto idx = core::output_index(ch);
    if (!idx) continue;
    Panel pa;
    pa.title = std::string(ch) + " on " + file;
    pa.x_label = "time (s)";
    pa.y_label = std::string(core::output_channels()[*idx].unit);
    for (std::size_t k = 0; k < curves.size(); ++k) {
      Series s{curves[k].name, k == 0 ? "#222" : colour(k), {}, {}, false, Series::Style::line, k == 0 ? 1.0 : 0.85};
      const auto& q = curves[k].seq;
      for (std::size_t t = 0; t < q.y.size(); ++t) {
        s.x.push_back(static_cast<double>(t) / double(core::kFps));
        s.y.push_back(q.is_valid(t) ? q.y[t][*idx] : std::nan(""));
      }
      pa.series.push_back(std::move(s));
    }
    panels.push_back(pa);
  }
  return svg_plot(panels, 900, 220);
}

std::string velocity_svg(const json& report, const std::map<std::string, PlotData>& plots) {
  std::vector<Panel> panels;
  const char* const groups[] = {"gaze (rad/s)", "head (deg/s)", "AU (intensity/s)"};
  for (std::size_t g = 0; g < 3; ++g) {
    Panel pa;
    pa.title = std::string("speed histogram, ") + groups[g] + " (last bin: overflow)";
    pa.x_label = "speed";
    pa.y_label = "fraction";
    bool real_done = false;
    std::size_t i = 0;
    for (const auto& name : condition_names(report)) {
      const auto it = plots.find(name);
      ++i;
      if (it == plots.end() || name == "GT-mismatched") continue;
      const auto& h = it->second.velocity[g];
      if (h.edges.size() < 2) continue;
      std::vector<double> edges = h.edges;
      edges.push_back(edges.back() + (edges[1] - edges[0]));  // draw the overflow bin one bin wide
      if (!real_done) {
        pa.series.push_back({"real B", "#222", edges, h.real, true, Series::Style::steps, 1.0});
        real_done = true;
      }
      pa.series.push_back({name, colour(i - 1), edges, h.gen, false, Series::Style::steps, 0.9});
    }
    panels.push_back(pa);
  }
  return svg_plot(panels, 760, 260);
}

std::string channels_svg(const json& report, const std::map<std::string, PlotData>& plots) {
  Panel ccc{"CCC per channel against the paired real frames", "channel (0-7 gaze, 8-10 head, 11-27 AU01…AU45)", "CCC", {}, false};
  Panel sr{"std / real std per channel", "channel", "ratio", {}, false};
  std::size_t i = 0;
  for (const auto& name : condition_names(report)) {
    const auto it = plots.find(name);
    ++i;
    if (it == plots.end()) continue;
    Series a{name, colour(i - 1), {}, {}, false, Series::Style::line, 0.9};
    Series b = a;
    for (std::size_t c = 0; c < core::kNumOutputs; ++c) {
      a.x.push_back(static_cast<double>(c));
      a.y.push_back(it->second.ccc[c]);
      b.x.push_back(static_cast<double>(c));
      b.y.push_back(it->second.std_ratio[c]);
    }
    ccc.series.push_back(a);
    if (name != "mean pose") sr.series.push_back(b);
  }
  return svg_plot({ccc, sr}, 900, 280);
}

std::string blinks_svg(const json& report, const std::map<std::string, PlotData>& plots) {
  Panel pa{"blink durations (AU45_r > 1.0 runs), A half", "duration (s)", "blinks", {}, false};
  const std::vector<double> edges = {0, 0.1, 0.2, 0.3, 0.5, 1.0, 1.5};
  std::size_t i = 0;
  for (const auto& name : condition_names(report)) {
    const auto it = plots.find(name);
    ++i;
    if (it == plots.end() || name == "GT-mismatched" || name == "mean pose") continue;
    std::vector<double> counts(edges.size() - 1, 0.0);
    for (const double d : it->second.blink_durations)
      for (std::size_t b = 0; b + 1 < edges.size(); ++b)
        if (d >= edges[b] && (d < edges[b + 1] || b + 2 == edges.size())) {
          counts[b] += 1;
          break;
        }
    pa.series.push_back({name, colour(i - 1), edges, counts, false, Series::Style::steps, 0.9});
  }
  return svg_plot({pa}, 760, 280);
}

bool write_file(const fs::path& p, const std::string& text, std::string& error) {
  std::ofstream f(p, std::ios::binary);
  f << text;
  f.close();
  if (!f) {
    error = p.string() + ": cannot write";
    return false;
  }
  return true;
}

std::string channels_csv(const json& report) {
  std::ostringstream o;
  o << "condition,channel,ccc,rmse,pearson,std,std_ratio_to_real\n";
  for (const auto& c : report["conditions"]) {
    const json& M = c["metrics"];
    for (std::size_t k = 0; k < core::kNumOutputs; ++k) {
      const std::string ch(core::output_channels()[k].name);
      auto v = [&](const json& j) {
        if (!j.is_number()) return std::string("");
        char b[32];
        std::snprintf(b, sizeof b, "%.6g", j.get<double>());
        return std::string(b);
      };
      o << c["name"].get<std::string>() << "," << ch << "," << v(M["agreement"]["pooled"]["ccc"][ch]) << ","
        << v(M["agreement"]["pooled"]["rmse"][ch]) << "," << v(M["agreement"]["pooled"]["pearson"][ch]) << ","
        << v(M["std"]["per_channel"][ch]) << "," << v(M["std"]["ratio_to_real"][ch]) << "\n";
    }
  }
  return o.str();
}

}  // namespace

bool write_report(const std::string& dir, const core::evaluation::Result& result, std::string& error) {
  const json& report = result.report;
  const std::map<std::string, PlotData>& plots = result.plots;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    error = dir + ": cannot create the report directory: " + ec.message();
    return false;
  }
  const fs::path d(dir);
  const auto pca_p = pca_panels(report, plots);
  const std::string pca = svg_plot(pca_p, 760, 360), cur = curves_svg(result.curves, report["inputs"]["names"][0].get<std::string>()), vel = velocity_svg(report, plots),
                    chn = channels_svg(report, plots), bl = blinks_svg(report, plots);
  if (!write_file(d / "report.json", report.dump(2) + "\n", error) || !write_file(d / "channels.csv", channels_csv(report), error) ||
      !write_file(d / "pca.svg", pca, error) || !write_file(d / "curves.svg", cur, error) ||
      !write_file(d / "velocity.svg", vel, error) || !write_file(d / "channels.svg", chn, error) ||
      !write_file(d / "blinks.svg", bl, error))
    return false;

  const auto names = condition_names(report);
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>behave evaluation report</title>\n"
       "<style>body{font-family:sans-serif;margin:24px;max-width:1200px;color:#222}"
       "table{border-collapse:collapse;margin:12px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
       "td:first-child,th:first-child{text-align:left}th{background:#f0f0f0}tr:hover td{background:#fffbe6}"
       ".help{color:#777;font-size:85%}.warn{color:#a50}section{margin-top:28px}svg{max-width:100%;height:auto}"
       "code{background:#f4f4f4;padding:0 3px}.grid{display:flex;flex-wrap:wrap;gap:8px}.grid>div{flex:0 0 560px}</style></head>\n<body>\n";
  h << "<h1>behave evaluation report</h1>\n<p>" << esc(report.value("behave", "")) << " — metrics of <code>evaluation.md</code>; seed "
    << report.value("seed", 0) << ".</p>\n";
  h << "<ul><li>Real test files: " << report["inputs"]["names"].size() << " (" << report["inputs"]["frames"].get<std::size_t>()
    << " valid frames)" << (report["inputs"]["audio"].empty() ? ", no audio (beat alignment off)" : ", with audio") << "</li>"
    << "<li>Halves for distribution metrics: " << esc(report["halves"]["rule"].get<std::string>()) << "</li>"
    << "<li>Normalised units: " << esc(report["normalisation"].get<std::string>()) << "</li>"
    << "<li>Mean pose: " << esc(report["mean_pose"].get<std::string>()) << "</li>"
    << (report["fgd_encoder"]["sha256"].get<std::string>().empty()
            ? "<li>FGD not scored: " + esc(report["fgd_encoder"]["trained_on"].get<std::string>()) + "</li>"
            : "<li>FGD encoder sha256 <code>" + esc(report["fgd_encoder"]["sha256"].get<std::string>()) + "</code>, trained on " +
                  esc(report["fgd_encoder"]["trained_on"].get<std::string>()) + " (" +
                  report["fgd_encoder"]["windows"].dump() + " windows)</li>");
  if (report.contains("coverage")) {
    const auto& w = report["coverage"]["whole_windows"];
    h << "<li>Windowed metrics (FGD, diversity): " << w["files"] << " file(s), " << w["frames"] << " frames";
    if (!w["left_out"].empty()) {
      h << "; left out, shorter than one " << w["window_frames"] << "-frame window:";
      for (const auto& n : w["left_out"]) h << " <code>" << esc(n.get<std::string>()) << "</code>";
    }
    h << "</li>";
  }
  h << "</ul>\n";
  for (const auto& w : report["warnings"]) h << "<p class=\"warn\">warning: " << esc(w.get<std::string>()) << "</p>\n";

  h << "<section><h2>Summary</h2><table id=\"summary\"><tr><th>metric</th>";
  for (const auto& n : names) h << "<th>" << esc(n) << "</th>";
  h << "</tr>\n";
  for (const Row& r : summary_rows()) {
    h << "<tr><td>" << esc(r.label) << "<div class=\"help\">" << esc(r.help) << "</div></td>";
    for (const auto& c : report["conditions"]) h << "<td>" << cell(c["metrics"], r.path, r.decimals) << "</td>";
    h << "</tr>\n";
  }
  h << "</table>\n<p class=\"help\">Conditions: ";
  for (const auto& c : report["conditions"])
    h << "<b>" << esc(c["name"].get<std::string>()) << "</b> = " << esc(c["source"].get<std::string>()) << "; ";
  h << "distribution metrics score each condition's A half against the real B half, coupling metrics (beat alignment, CCC, RMSE) "
       "pair each file with its own real behaviour and audio.</p></section>\n";

  h << "<section><h2>PCA projection</h2><div class=\"grid\">";
  for (const auto& p : pca_p) h << "<div>" << svg_plot({p}, 560, 340) << "</div>";
  h << "</div><p class=\"help\">Standardised with the real B frames; 1000 seeded frames of each set. Shift and spread are in the "
       "summary table.</p></section>\n";
  h << "<section><h2>Curves: real against generated</h2>" << cur << "</section>\n";
  h << "<section><h2>Speed histograms</h2>" << vel << "</section>\n";
  h << "<section><h2>Per channel</h2>" << chn
    << "<p><button id=\"toggle\" type=\"button\">show the per-channel table</button></p><div id=\"channels\" hidden><table><tr><th>channel</th>";
  for (const auto& n : names) h << "<th>CCC " << esc(n) << "</th>";
  for (const auto& n : names) h << "<th>RMSE " << esc(n) << "</th>";
  h << "</tr>\n";
  for (std::size_t k = 0; k < core::kNumOutputs; ++k) {
    const std::string ch(core::output_channels()[k].name);
    h << "<tr><td>" << ch << "</td>";
    for (const auto& c : report["conditions"]) h << "<td>" << cell(c["metrics"], {"agreement", "pooled", "ccc", ch}, 3) << "</td>";
    for (const auto& c : report["conditions"]) h << "<td>" << cell(c["metrics"], {"agreement", "pooled", "rmse", ch}, 4) << "</td>";
    h << "</tr>\n";
  }
  h << "</table></div></section>\n";
  h << "<section><h2>Blinks</h2>" << bl << "</section>\n";
  h << "<p class=\"help\">Every number is in <a href=\"report.json\">report.json</a>; per-channel figures in "
       "<a href=\"channels.csv\">channels.csv</a>.</p>\n";
  h << "<script>\n"
       "(function () {\n"
       "  var b = document.getElementById('toggle'), t = document.getElementById('channels');\n"
       "  b.addEventListener('click', function () {\n"
       "    t.hidden = !t.hidden;\n"
       "    b.textContent = t.hidden ? 'show the per-channel table' : 'hide the per-channel table';\n"
       "  });\n"
       "  document.body.setAttribute('data-plots', String(document.querySelectorAll('svg').length));\n"
       "  document.body.setAttribute('data-report-ready', '1');\n"
       "})();\n"
       "</script>\n</body></html>\n";
  return write_file(d / "index.html", h.str(), error);
}

}  // namespace behave::tools
