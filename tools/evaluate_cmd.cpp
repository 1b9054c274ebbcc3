// `behave evaluate` (evaluation.md): reads real and generated OpenFace CSVs (and optionally the
// audio), builds the control conditions, computes every metric per condition and writes the
// report: report.json with every number, channels.csv, SVG plots and index.html.
#include "evaluate_cmd.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/channels.hpp"
#include "behave/core/corpus.hpp"
#include "behave/core/fgd.hpp"
#include "behave/core/manifest.hpp"
#include "behave/core/metrics.hpp"
#include "behave/core/rng.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "behave/version.hpp"
#include "eval_report.hpp"

namespace behave::tools {

namespace {

namespace fs = std::filesystem;
namespace m = core::metrics;
using nlohmann::json;

class EvalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct EvaluateArgs {
  std::string real, audio, model, train_real, fgd_encoder, output;
  std::vector<std::string> generated;
  std::size_t max_frames = 4000;
  std::uint64_t seed = 1;
  int fgd_epochs = 1;
  int fgd_min_steps = 1500;
  bool quiet = false;
};

constexpr int kWindow = 120;

// ---- Inputs -----------------------------------------------------------------------------------

std::vector<std::string> list_csvs(const std::string& path, const std::string& what) {
  std::error_code ec;
  if (fs::is_regular_file(path, ec)) return {path};
  if (!fs::is_directory(path, ec)) throw EvalError(what + " " + path + ": no such file or directory");
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(path, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (e.is_regular_file() && ext == ".csv") out.push_back(e.path().string());
  }
  if (ec) throw EvalError(what + " " + path + ": cannot be listed: " + ec.message());
  std::sort(out.begin(), out.end());
  if (out.empty()) throw EvalError(what + " " + path + ": the directory has no .csv file");
  return out;
}

// The file's name up to its first dot: "talk01.openface.csv" and "talk01.csv" both give "talk01".
std::string key_of(const std::string& path) {
  const std::string f = fs::path(path).filename().string();
  return f.substr(0, f.find('.'));
}

m::Sequence to_sequence(const core::BehaviourTrack& t) {
  m::Sequence s;
  s.y = t.y;
  s.valid = t.valid;
  return s;
}

core::BehaviourTrack read_track(const std::string& path, const std::string& what) {
  core::BehaviourTrack t;
  try {
    t = core::read_behaviour_csv(path);
  } catch (const core::CorpusError& e) {
    throw EvalError(what + ": " + e.what());
  }
  if (!t.first_non_finite.empty())
    throw EvalError(what + ": " + t.first_non_finite + " is NaN or infinite (OpenFace writes finite numbers; fix or remove the row)");
  if (t.y.size() < static_cast<std::size_t>(kWindow))
    throw EvalError(what + ": " + path + " has " + std::to_string(t.y.size()) + " frames (" +
                    std::to_string(static_cast<double>(t.y.size()) / 30.0).substr(0, 5) +
                    " s), shorter than one 120-frame window (4 s)");
  const auto valid = static_cast<std::size_t>(std::count(t.valid.begin(), t.valid.end(), 1));
  if (valid == 0) throw EvalError(what + ": " + path + ": no valid frame (success, confidence and ranges, model.md §11)");
  return t;
}

struct Condition {
  std::string name, kind;                // kind: gt, gt_mismatched, mean_pose, model
  std::string source;                    // what it is, for the report
  std::vector<m::Sequence> out;          // per test file, paired with real[i] for coupling metrics
  std::vector<m::Sequence> half_a;       // its output on the A half, for distribution metrics
  json metrics;
};

struct Inputs {
  std::vector<std::string> names;
  std::vector<m::Sequence> real;
  std::vector<std::vector<float>> loudness;  // per file, empty without --audio
  std::vector<std::string> real_paths, audio_paths;
  std::vector<m::Sequence> real_a, real_b;   // the halves
  std::vector<std::string> a_names, b_names;
  std::string halves_rule;
  m::ChannelValues norm_min{}, norm_max{};
  std::string norm_source;
  m::ChannelValues mean_pose{};
  std::string mean_pose_source;
  std::vector<m::Sequence> train_real;       // --train-real, else empty
  json invalid_counts = json::object();
  std::vector<std::string> warnings;
};

std::string find_audio(const std::string& audio, const std::string& key, std::size_t n_files) {
  std::error_code ec;
  if (fs::is_regular_file(audio, ec)) {
    if (n_files != 1) throw EvalError("--audio " + audio + " is one file but there are " + std::to_string(n_files) + " test files; give a directory");
    return audio;
  }
  if (!fs::is_directory(audio, ec)) throw EvalError("--audio " + audio + ": no such file or directory");
  for (const char* ext : {".wav", ".WAV", ".flac", ".ogg"}) {
    const fs::path p = fs::path(audio) / (key + ext);
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  throw EvalError("--audio " + audio + ": no audio for test file " + key + " (looked for " + key + ".wav, .flac, .ogg)");
}

std::vector<float> loudness_of(const std::string& path) {
  std::vector<float> audio;
  try {
    audio = features::load_audio(path);
  } catch (const features::AudioError& e) {
    throw EvalError(std::string("--audio: ") + e.what());
  }
  const features::Features f = features::extract(audio);
  std::vector<float> l;
  l.reserve(f.frames.size());
  for (const auto& fr : f.frames) l.push_back(fr.v[0]);
  return l;
}

// Splits into halves A and B: alternate files in name order; one file is split in time.
void make_halves(Inputs& in) {
  const std::size_t n = in.real.size();
  if (n >= 2) {
    for (std::size_t i = 0; i < n; ++i) {
      (i % 2 == 0 ? in.real_a : in.real_b).push_back(in.real[i]);
      (i % 2 == 0 ? in.a_names : in.b_names).push_back(in.names[i]);
    }
    in.halves_rule = "files alternately in name order (A: 1st, 3rd, …; B: 2nd, 4th, …)";
  } else {
    in.halves_rule = "one test file: A is its first half in time, B its second half";
    in.a_names = {in.names[0] + "[first half]"};
    in.b_names = {in.names[0] + "[second half]"};
  }
}

// The A-half part of per-file outputs (with one file, its first half in time).
std::vector<m::Sequence> half_a_of(const std::vector<m::Sequence>& out) {
  std::vector<m::Sequence> a;
  if (out.size() >= 2) {
    for (std::size_t i = 0; i < out.size(); i += 2) a.push_back(out[i]);
  } else {
    m::Sequence s = out[0];
    const std::size_t h = s.y.size() / 2;
    s.y.resize(h);
    if (!s.valid.empty()) s.valid.resize(h);
    a.push_back(std::move(s));
  }
  return a;
}

m::Sequence crop(m::Sequence s, std::size_t n) {
  if (s.y.size() > n) {
    s.y.resize(n);
    if (!s.valid.empty()) s.valid.resize(n);
  }
  return s;
}

// ---- Conditions -------------------------------------------------------------------------------

// A seeded cyclic permutation (Sattolo): no file keeps its own audio.
std::vector<std::size_t> derangement(std::size_t n, std::uint64_t seed) {
  std::vector<std::size_t> p(n);
  std::iota(p.begin(), p.end(), 0);
  core::Rng rng(seed);
  for (std::size_t i = n; i > 1; --i) std::swap(p[i - 1], p[rng.below(i - 1)]);
  return p;
}

m::Sequence rotate_half(const m::Sequence& s) {
  m::Sequence r = s;
  const std::size_t h = s.y.size() / 2;
  std::rotate(r.y.begin(), r.y.begin() + static_cast<std::ptrdiff_t>(h), r.y.end());
  if (!r.valid.empty()) std::rotate(r.valid.begin(), r.valid.begin() + static_cast<std::ptrdiff_t>(h), r.valid.end());
  return r;
}

Condition gt_condition(const Inputs& in) {
  Condition c{"GT", "gt", "real behaviour with its own audio", in.real, {}, {}};
  c.half_a = half_a_of(c.out);
  return c;
}

Condition mismatched_condition(const Inputs& in, std::uint64_t seed, json& pairing) {
  Condition c{"GT-mismatched", "gt_mismatched", "", {}, {}, {}};
  const std::size_t n = in.real.size();
  pairing = json::array();
  if (n >= 2) {
    const auto p = derangement(n, seed);
    for (std::size_t i = 0; i < n; ++i) {
      c.out.push_back(crop(in.real[p[i]], in.real[i].y.size()));
      pairing.push_back({{"audio_of", in.names[i]}, {"behaviour_of", in.names[p[i]]}});
    }
    c.source = "the real behaviour of another test file (seeded derangement), cropped to the shorter length";
  } else {
    c.out.push_back(rotate_half(in.real[0]));
    pairing.push_back({{"audio_of", in.names[0]}, {"behaviour_of", in.names[0] + " rotated by half its length"}});
    c.source = "one test file: its real behaviour rotated in time by half its length";
  }
  // Distribution metrics score GT and GT-mismatched alike by construction: the same frames.
  c.half_a = half_a_of(in.real);
  return c;
}

Condition mean_pose_condition(const Inputs& in) {
  Condition c{"mean pose", "mean_pose", "every frame = " + in.mean_pose_source, {}, {}, {}};
  m::Frame f{};
  for (std::size_t k = 0; k < f.size(); ++k) f[k] = static_cast<float>(in.mean_pose[k]);
  for (const auto& r : in.real) {
    m::Sequence s;
    s.y.assign(r.y.size(), f);
    c.out.push_back(std::move(s));
  }
  c.half_a = half_a_of(c.out);
  return c;
}

Condition model_condition(Inputs& in, const std::string& label, const std::string& path) {
  const auto files = list_csvs(path, "--generated");
  Condition c{label, "model", path, {}, {}, {}};
  std::map<std::string, std::string> by_key;
  for (const auto& f : files) {
    const std::string k = key_of(f);
    if (by_key.count(k))
      throw EvalError("--generated " + path + ": two files for test file " + k + ": " + by_key[k] + " and " + f);
    by_key[k] = f;
  }
  const bool single = files.size() == 1 && in.real.size() == 1;
  std::set<std::string> used;
  for (std::size_t i = 0; i < in.real.size(); ++i) {
    std::string gp;
    if (single) {
      gp = files[0];
    } else {
      const auto it = by_key.find(in.names[i]);
      if (it == by_key.end())
        throw EvalError("--generated " + path + ": no generated file for the real file " + in.real_paths[i] + " (expected " +
                        in.names[i] + ".csv or " + in.names[i] + ".<anything>.csv)");
      gp = it->second;
    }
    used.insert(gp);
    const core::BehaviourTrack t = read_track(gp, "--generated");
    const std::size_t nr = in.real[i].y.size(), ng = t.y.size();
    const double diff_s = std::abs(static_cast<double>(nr) - static_cast<double>(ng)) / 30.0;
    if (diff_s > 0.5)
      throw EvalError("--generated " + gp + ": " + std::to_string(ng) + " frames, but the real file " + in.real_paths[i] +
                      " has " + std::to_string(nr) + ": they differ by more than 0.5 s (same recording? same frame rate?)");
    if (ng + 1 < nr)  // shorter generated output: the real frames beyond it are not scored by coupling metrics
      in.warnings.push_back(gp + ": " + std::to_string(ng) + " frames, the real file has " + std::to_string(nr));
    c.out.push_back(crop(to_sequence(t), nr));
  }
  for (const auto& f : files)
    if (!used.count(f)) in.warnings.push_back(f + ": no real file of that name; ignored");
  c.half_a = half_a_of(c.out);
  return c;
}

// ---- Metrics ----------------------------------------------------------------------------------

json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json opt(const std::optional<double>& v) { return v ? num(*v) : json(nullptr); }

json channel_object(const m::ChannelValues& v) {
  json o = json::object();
  for (std::size_t c = 0; c < core::kNumOutputs; ++c) o[std::string(core::output_channels()[c].name)] = num(v[c]);
  return o;
}

const std::array<core::Group, 3> kGroups = {core::Group::gaze, core::Group::head, core::Group::au};

// Rows of the valid frames of a set, subsampled to at most `max` with the seed; for KDE/PCA.
struct Rows {
  std::vector<const float*> rows;
  std::vector<std::size_t> per_file;  // kept rows per sequence
};
Rows rows_of(const std::vector<m::Sequence>& seqs, std::size_t max, std::uint64_t seed) {
  Rows r;
  std::vector<const float*> all;
  std::vector<std::size_t> file_of;
  for (std::size_t s = 0; s < seqs.size(); ++s)
    for (std::size_t t = 0; t < seqs[s].y.size(); ++t)
      if (seqs[s].is_valid(t)) {
        all.push_back(seqs[s].y[t].data());
        file_of.push_back(s);
      }
  r.per_file.assign(seqs.size(), 0);
  for (const std::size_t i : m::subsample(all.size(), max, seed)) {
    r.rows.push_back(all[i]);
    ++r.per_file[file_of[i]];
  }
  return r;
}

// Three folds by file when there are at least three files with rows, else contiguous thirds.
std::vector<std::vector<const float*>> folds_of(const Rows& r) {
  std::vector<std::size_t> sizes;
  for (const auto n : r.per_file)
    if (n > 0) sizes.push_back(n);
  std::vector<std::vector<const float*>> folds;
  if (sizes.size() >= 3) {
    const auto f = m::folds_by_file(sizes, 3);
    std::vector<std::size_t> start(sizes.size() + 1, 0);
    for (std::size_t i = 0; i < sizes.size(); ++i) start[i + 1] = start[i] + sizes[i];
    for (const auto& files : f) {
      folds.emplace_back();
      for (const int i : files)
        folds.back().insert(folds.back().end(), r.rows.begin() + static_cast<std::ptrdiff_t>(start[i]),
                            r.rows.begin() + static_cast<std::ptrdiff_t>(start[i + 1]));
    }
  } else {
    const std::size_t n = r.rows.size();
    for (int k = 0; k < 3; ++k)
      folds.emplace_back(r.rows.begin() + static_cast<std::ptrdiff_t>(n * k / 3),
                         r.rows.begin() + static_cast<std::ptrdiff_t>(n * (k + 1) / 3));
  }
  return folds;
}

json kde_direction(const Rows& fit, const Rows& score) {
  const m::KdeBandwidth bw = m::kde_select_bandwidth(folds_of(fit), core::kNumOutputs);
  const m::KdeScore s = m::kde_score(fit.rows, score.rows, core::kNumOutputs, bw.h);
  json cv = json::array();
  for (std::size_t i = 0; i < bw.grid.size(); ++i) cv.push_back({{"h", bw.grid[i]}, {"mean_loglik", num(bw.mean_loglik[i])}});
  return {{"mean", num(s.mean)}, {"std", num(s.std)}, {"h", s.h}, {"n_fit", s.n_fit}, {"n_score", s.n_score}, {"cv", cv}};
}

struct Context {
  const Inputs* in;
  const EvaluateArgs* args;
  const core::FgdEncoder* fgd;
  std::vector<m::Sequence> real_b_norm;
  std::vector<std::array<double, core::kFgdLatent>> real_b_latents;
  m::Dynamics gt_dynamics;
  m::BlinkReport real_b_blinks;
  m::AuStats real_b_au;
  double gt_diversity = 0, gt_l1div = 0;
};

std::vector<m::Sequence> normalised(const std::vector<m::Sequence>& s, const m::ChannelValues& lo,
                                    const m::ChannelValues& hi) {
  std::vector<m::Sequence> o;
  o.reserve(s.size());
  for (const auto& x : s) o.push_back(m::normalise(x, lo, hi));
  return o;
}

std::vector<core::FgdWindow> fgd_windows(const std::vector<m::Sequence>& seqs, const core::FgdInfo& info, int hop) {
  m::ChannelValues lo, hi;
  for (std::size_t c = 0; c < lo.size(); ++c) {
    lo[c] = info.norm_min[c];
    hi[c] = info.norm_max[c];
  }
  std::vector<core::FgdWindow> out;
  for (const auto& s : seqs)
    for (const auto& w : m::extract_windows(m::normalise(s, lo, hi), kWindow, hop)) {
      core::FgdWindow f;
      f.reserve(static_cast<std::size_t>(kWindow) * core::kNumOutputs);
      for (const auto& fr : w) f.insert(f.end(), fr.begin(), fr.end());
      out.push_back(std::move(f));
    }
  return out;
}

double fgd_of(const std::vector<std::array<double, core::kFgdLatent>>& a,
              const std::vector<std::array<double, core::kFgdLatent>>& b) {
  auto rows = [](const std::vector<std::array<double, core::kFgdLatent>>& z, std::vector<float>& store) {
    store.clear();
    for (const auto& v : z)
      for (const double x : v) store.push_back(static_cast<float>(x));
    std::vector<const float*> r;
    for (std::size_t i = 0; i < z.size(); ++i) r.push_back(store.data() + i * core::kFgdLatent);
    return r;
  };
  std::vector<float> sa, sb;
  const auto ra = rows(a, sa);
  const auto rb = rows(b, sb);
  return m::frechet_distance(m::mean_cov(ra, core::kFgdLatent), m::mean_cov(rb, core::kFgdLatent));
}

json blink_json(const m::BlinkStats& b) {
  auto summ = [](const m::Summary& s) {
    return json{{"n", s.n}, {"mean", num(s.mean)}, {"median", num(s.median)}, {"p5", num(s.p5)}, {"p95", num(s.p95)}};
  };
  return {{"count", b.count}, {"valid_minutes", b.valid_minutes}, {"rate_per_min", num(b.rate_per_min)},
          {"durations_s", summ(b.durations)}, {"intervals_s", summ(b.intervals)}};
}

double w1_or_nan(const std::vector<double>& a, const std::vector<double>& b) {
  return a.empty() || b.empty() ? std::nan("") : m::wasserstein1(a, b);
}

double ratio(double a, double b) { return std::isfinite(a) && std::isfinite(b) && b != 0.0 ? a / b : std::nan(""); }

void compute_metrics(Condition& c, const Context& ctx, std::map<std::string, PlotData>& plots) {
  const Inputs& in = *ctx.in;
  const EvaluateArgs& a = *ctx.args;
  json& M = c.metrics;
  PlotData& pd = plots[c.name];

  // §3.1 KDE, both directions, raw and normalised units. Subsampling seeds differ per set.
  {
    json kde;
    for (const bool norm : {false, true}) {
      std::vector<m::Sequence> ca = norm ? normalised(c.half_a, in.norm_min, in.norm_max) : c.half_a;
      std::vector<m::Sequence> rb = norm ? ctx.real_b_norm : in.real_b;
      const Rows gen = rows_of(ca, a.max_frames, a.seed + 11);
      const Rows real = rows_of(rb, a.max_frames, a.seed + 12);
      kde[norm ? "normalised" : "raw"] = {{"forward", kde_direction(gen, real)}, {"reverse", kde_direction(real, gen)}};
    }
    M["kde"] = kde;
  }
  // §3.2 PCA in the plane of the real B frames.
  {
    const Rows gen = rows_of(c.half_a, a.max_frames, a.seed + 21);
    const Rows real = rows_of(in.real_b, a.max_frames, a.seed + 22);
    const m::Pca2 p = m::pca2(real.rows, gen.rows, core::kNumOutputs);
    M["pca"] = {{"shift", num(p.shift)}, {"spread", num(p.spread)},
                {"explained_ratio", {p.explained_ratio[0], p.explained_ratio[1]}}, {"n_real", real.rows.size()},
                {"n_generated", gen.rows.size()}};
    const auto pr = m::subsample(p.real_proj.size(), 1000, a.seed + 23);
    const auto pg = m::subsample(p.gen_proj.size(), 1000, a.seed + 24);
    for (const auto i : pr) pd.pca_real.push_back(p.real_proj[i]);
    for (const auto i : pg) pd.pca_gen.push_back(p.gen_proj[i]);
    pd.pca_explained = p.explained_ratio;
  }
  // §4.1 FGD.
  {
    const auto w = fgd_windows(c.half_a, ctx.fgd->info(), 30);
    if (w.size() >= 2 && ctx.real_b_latents.size() >= 2) {
      M["fgd"] = {{"value", num(fgd_of(ctx.fgd->encode(w), ctx.real_b_latents))}, {"windows", w.size()},
                  {"windows_real", ctx.real_b_latents.size()}, {"encoder_sha256", ctx.fgd->hash()}};
    } else {
      M["fgd"] = {{"value", nullptr}, {"windows", w.size()}, {"windows_real", ctx.real_b_latents.size()},
                  {"note", "fewer than 2 windows of 120 valid frames"}};
    }
  }
  // §4.2 acceleration and jerk on every test file.
  {
    const m::Dynamics d = m::acceleration_jerk(c.out, true);
    json g = json::object();
    for (const auto grp : kGroups) {
      const auto gi = static_cast<std::size_t>(grp);
      g[std::string(core::group_name(grp))] = {{"mean_abs_acc", num(d.group_acc[gi])},
                                               {"mean_abs_jerk", num(d.group_jerk[gi])},
                                               {"acc_ratio_to_gt", num(ratio(d.group_acc[gi], ctx.gt_dynamics.group_acc[gi]))},
                                               {"jerk_ratio_to_gt", num(ratio(d.group_jerk[gi], ctx.gt_dynamics.group_jerk[gi]))}};
    }
    M["dynamics"] = {{"groups", g}, {"units", "per s^2 and per s^3; head in degrees, gaze radians / unit vectors, AU intensity"},
                     {"samples", d.n_acc}};
  }
  // §4.3 velocity-histogram Hellinger distance per group (A half against real B).
  {
    json h = json::object();
    for (const auto grp : kGroups) {
      const m::HistogramPair hp = m::velocity_histograms(c.half_a, in.real_b, grp, 40, m::Kinematic::speed, true);
      h[std::string(core::group_name(grp))] = {{"hellinger", num(hp.hellinger)}, {"n", hp.n_gen}, {"n_real", hp.n_real}};
      pd.velocity[static_cast<std::size_t>(grp)] = hp;
    }
    M["velocity_hellinger"] = h;
  }
  // §4.4 beat alignment with the audio's loudness peaks.
  if (!in.loudness.empty() && c.kind != "mean_pose") {
    json ba = json::object();
    for (const bool brows : {false, true}) {
      std::vector<m::BeatFile> files;
      for (std::size_t i = 0; i < c.out.size(); ++i) {
        const std::size_t n = std::min(c.out[i].y.size(), in.loudness[i].size());
        const m::Sequence s = crop(c.out[i], n);
        std::vector<float> l(in.loudness[i].begin(), in.loudness[i].begin() + static_cast<std::ptrdiff_t>(n));
        files.push_back({brows ? m::eyebrow_beats(s) : m::motion_beats_head(s), m::loudness_beats(l)});
      }
      const m::PooledBeatAlignment p = m::beat_alignment_pooled(files);
      ba[brows ? "eyebrows" : "head"] = {{"over_motion_beats", opt(p.pooled.over_motion)},
                                         {"over_audio_beats", opt(p.pooled.over_audio)},
                                         {"motion_beats", p.pooled.n_motion},
                                         {"audio_beats", p.pooled.n_audio},
                                         {"files_used", p.files_used}};
    }
    ba["sigma_s"] = 0.1;
    M["beat_alignment"] = ba;
  } else {
    M["beat_alignment"] = {{"note", in.loudness.empty() ? "no --audio given" : "n/a: the mean pose has no motion beats"}};
  }
  // §4.5 CCC, RMSE and Pearson against the paired real frames.
  {
    std::vector<m::SequencePair> pairs;
    for (std::size_t i = 0; i < c.out.size(); ++i) pairs.push_back({&c.out[i], &in.real[i]});
    const m::AgreementOverFiles ag = m::agreement_over_files(pairs);
    const m::ChannelAgreement& p = ag.pooled;
    json groups = json::object();
    for (const auto grp : kGroups)
      groups[std::string(core::group_name(grp))] = {{"ccc", num(m::group_mean(p.ccc, grp))},
                                                    {"rmse", num(m::group_mean(p.rmse, grp))},
                                                    {"pearson", num(m::group_mean(p.pearson, grp))}};
    double ccc_all = 0;
    for (const double v : p.ccc) ccc_all += v;
    M["agreement"] = {{"pooled", {{"ccc", channel_object(p.ccc)}, {"rmse", channel_object(p.rmse)}, {"pearson", channel_object(p.pearson)}}},
                      {"per_file", {{"ccc_mean", channel_object(ag.ccc_mean)}, {"ccc_std", channel_object(ag.ccc_std)},
                                    {"rmse_mean", channel_object(ag.rmse_mean)}, {"rmse_std", channel_object(ag.rmse_std)}}},
                      {"groups", groups},
                      {"mean_ccc", num(ccc_all / static_cast<double>(core::kNumOutputs))},
                      {"frames", p.n}};
    pd.ccc = p.ccc;
    pd.rmse = p.rmse;
  }
  // §4.6 blinks and §4.7 AU activation (A half; the reference is the real B half).
  {
    const m::BlinkReport b = m::blink_stats(c.half_a);
    M["blinks"] = {{"all_runs", blink_json(b.all)},
                   {"runs_at_least_0_1s", blink_json(b.min_duration)},
                   {"w1_durations_to_real", num(w1_or_nan(b.all.durations_s, ctx.real_b_blinks.all.durations_s))},
                   {"w1_intervals_to_real", num(w1_or_nan(b.all.intervals_s, ctx.real_b_blinks.all.intervals_s))},
                   {"threshold", 1.0}};
    pd.blink_durations = b.all.durations_s;
    const m::AuStats au = m::au_activation(c.half_a);
    json per = json::object();
    for (std::size_t k = 0; k < core::kNumAu; ++k)
      per[std::string(core::output_channels()[core::kNumGaze + core::kNumHead + k].name)] = {
          {"activation_rate", num(au.activation_rate[k])}, {"mean_event_s", num(au.mean_event_s[k])},
          {"mean_active_intensity", num(au.mean_active_intensity[k])}, {"mean", num(au.mean[k])}, {"std", num(au.std[k])},
          {"std_ratio_to_real", num(ratio(au.std[k], ctx.real_b_au.std[k]))}, {"events", au.n_events[k]}};
    M["au_activation"] = {{"per_au", per},
                          {"cooccurrence_distance_to_real", num(m::frobenius(au.cooccurrence, ctx.real_b_au.cooccurrence))}};
    pd.cooccurrence = au.cooccurrence;
  }
  // Per-channel std against the real test frames (a quick regression-to-the-mean check).
  {
    const m::ChannelValues sg = m::channel_std(c.out), sr = m::channel_std(in.real);
    m::ChannelValues r{};
    for (std::size_t k = 0; k < r.size(); ++k) r[k] = ratio(sg[k], sr[k]);
    M["std"] = {{"per_channel", channel_object(sg)}, {"ratio_to_real", channel_object(r)}};
    pd.std_ratio = r;
  }
  // §4.8 diversity across inputs and L1div (normalised units).
  {
    const auto norm = normalised(c.out, in.norm_min, in.norm_max);
    std::vector<std::vector<m::Window>> w;
    std::size_t with = 0;
    for (const auto& s : norm) {
      w.push_back(m::extract_windows(s, kWindow, 30));
      with += w.back().empty() ? 0 : 1;
    }
    const double across = with >= 2 ? m::diversity_across(w, 1000, a.seed + 41) : std::nan("");
    const double l1 = m::l1div(norm);
    M["diversity"] = {{"across_inputs", num(across)}, {"across_inputs_gt", num(ctx.gt_diversity)},
                      {"l1div", num(l1)}, {"l1div_gt", num(ctx.gt_l1div)}, {"pairs", 1000},
                      {"within_input", "not computed: outputs are files (deterministic runs); generate K stochastic runs to measure it"}};
  }
}

// ---- The command ------------------------------------------------------------------------------

int run_evaluate(const EvaluateArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  auto say = [&](const std::string& s) {
    if (!a.quiet) std::fprintf(stderr, "behave evaluate: %s\n", s.c_str());
  };
  Inputs in;
  std::vector<Condition> conds;
  json report;
  std::map<std::string, PlotData> plots;
  try {
    if (a.generated.empty()) throw EvalError("give at least one --generated");
    for (const auto& p : list_csvs(a.real, "--real")) {
      const std::string k = key_of(p);
      if (std::find(in.names.begin(), in.names.end(), k) != in.names.end())
        throw EvalError("--real " + a.real + ": two files for test file " + k);
      const core::BehaviourTrack t = read_track(p, "--real");
      for (const auto& w : t.warnings) in.warnings.push_back(w);
      in.names.push_back(k);
      in.real_paths.push_back(p);
      in.real.push_back(to_sequence(t));
      json inv = json::object();
      for (int r = 0; r < static_cast<int>(core::InvalidReason::count); ++r)
        if (t.invalid[static_cast<std::size_t>(r)] > 0)
          inv[core::invalid_reason_name(static_cast<core::InvalidReason>(r))] = t.invalid[static_cast<std::size_t>(r)];
      in.invalid_counts[k] = inv;
    }
    say(std::to_string(in.real.size()) + " real file(s), " + std::to_string(m::count_valid(in.real)) + " valid frames");
    if (!a.audio.empty()) {
      for (std::size_t i = 0; i < in.real.size(); ++i) {
        const std::string ap = find_audio(a.audio, in.names[i], in.real.size());
        in.audio_paths.push_back(ap);
        in.loudness.push_back(loudness_of(ap));
        const double d = std::abs(static_cast<double>(in.loudness.back().size()) - static_cast<double>(in.real[i].y.size())) / 30.0;
        if (d > 0.5)
          throw EvalError("--audio " + ap + " gives " + std::to_string(in.loudness.back().size()) + " frames but " + in.real_paths[i] +
                          " has " + std::to_string(in.real[i].y.size()) + ": more than 0.5 s apart (not the same recording?)");
      }
      say("audio: loudness of " + std::to_string(in.loudness.size()) + " file(s)");
    }
    // Every generated set is read and checked before anything long runs (the FGD training).
    std::vector<Condition> model_conds;
    std::set<std::string> labels = {"GT", "GT-mismatched", "mean pose"};
    for (const auto& g : a.generated) {
      std::string label, path = g;
      const auto eq = g.find('=');
      if (eq != std::string::npos && eq > 0) {
        label = g.substr(0, eq);
        path = g.substr(eq + 1);
      } else {
        label = fs::path(g).filename().string();
        if (label.empty()) label = fs::path(g).parent_path().filename().string();
      }
      if (!labels.insert(label).second) throw EvalError("--generated: two conditions are called " + label + "; name them NAME=PATH");
      model_conds.push_back(model_condition(in, label, path));
    }
    if (!a.train_real.empty())
      for (const auto& p : list_csvs(a.train_real, "--train-real")) in.train_real.push_back(to_sequence(read_track(p, "--train-real")));
    make_halves(in);
    if (in.real.size() == 1) {
      in.real_a = half_a_of(in.real);
      m::Sequence b = in.real[0];
      const std::size_t h = b.y.size() / 2;
      b.y.erase(b.y.begin(), b.y.begin() + static_cast<std::ptrdiff_t>(h));
      b.valid.erase(b.valid.begin(), b.valid.begin() + static_cast<std::ptrdiff_t>(h));
      in.real_b = {b};
    }

    // Normalisation: the bundle's min-max scaling, else fitted on the real frames.
    const std::vector<m::Sequence>& fit_set = in.train_real.empty() ? in.real : in.train_real;
    if (!a.model.empty()) {
      core::Manifest man;
      try {
        man = core::read_manifest(a.model);
      } catch (const core::BundleError& e) {
        throw EvalError(std::string("--model: ") + e.what());
      }
      for (std::size_t k = 0; k < core::kNumOutputs; ++k) {
        in.norm_min[k] = man.outputs[k].min;
        in.norm_max[k] = man.outputs[k].max;
      }
      in.norm_source = "the min-max scaling of bundle " + a.model;
    } else {
      for (std::size_t k = 0; k < core::kNumOutputs; ++k) {
        in.norm_min[k] = 1e300;
        in.norm_max[k] = -1e300;
      }
      for (const auto& s : fit_set)
        for (std::size_t t = 0; t < s.y.size(); ++t)
          if (s.is_valid(t))
            for (std::size_t k = 0; k < core::kNumOutputs; ++k) {
              in.norm_min[k] = std::min(in.norm_min[k], static_cast<double>(s.y[t][k]));
              in.norm_max[k] = std::max(in.norm_max[k], static_cast<double>(s.y[t][k]));
            }
      in.norm_source = std::string("min-max fitted on the ") + (in.train_real.empty() ? "real test" : "--train-real") + " frames";
    }
    in.mean_pose = m::channel_mean(fit_set);
    in.mean_pose_source = in.train_real.empty()
                              ? "the per-channel mean of the real test frames (no --train-real given)"
                              : "the per-channel mean of the --train-real frames";

    // FGD encoder: loaded, or trained on real windows (the training split when given).
    std::unique_ptr<core::FgdEncoder> fgd;
    if (!a.fgd_encoder.empty() && fs::exists(fs::path(a.fgd_encoder) / "fgd.json")) {
      try {
        fgd = std::make_unique<core::FgdEncoder>(core::FgdEncoder::load(a.fgd_encoder));
      } catch (const core::BundleError& e) {
        throw EvalError(std::string("--fgd-encoder: ") + e.what());
      }
      say("FGD encoder " + a.fgd_encoder + " (sha256 " + fgd->hash().substr(0, 12) + "…)");
    } else {
      core::FgdInfo info;
      for (std::size_t k = 0; k < core::kNumOutputs; ++k) {
        info.norm_min[k] = in.norm_min[k];
        info.norm_max[k] = in.norm_max[k];
      }
      const std::vector<m::Sequence>& src = in.train_real.empty() ? in.real_b : in.train_real;
      info.trained_on = in.train_real.empty() ? "the real B half of the test files (no --train-real given)"
                                              : "the --train-real files " + a.train_real;
      const auto w = fgd_windows(src, info, 9);
      if (w.empty()) throw EvalError("FGD: no window of 120 valid frames in " + info.trained_on);
      core::FgdTrainOptions fo;
      fo.epochs = a.fgd_epochs;
      fo.min_steps = a.fgd_min_steps;
      fo.seed = a.seed;
      say("training the FGD autoencoder on " + std::to_string(w.size()) + " windows (at least " + std::to_string(fo.epochs) +
          " epochs and " + std::to_string(fo.min_steps) + " steps)");
      fgd = std::make_unique<core::FgdEncoder>(core::FgdEncoder::train(w, fo, info, [&](int e, int n, double loss) {
        if (!a.quiet && (e % 10 == 0 || e == n)) std::fprintf(stderr, "  epoch %d/%d  mse %.5f\n", e, n, loss);
      }));
      fgd->save(a.fgd_encoder.empty() ? (fs::path(a.output) / "fgd-encoder").string() : a.fgd_encoder);
    }

    Context ctx;
    ctx.in = &in;
    ctx.args = &a;
    ctx.fgd = fgd.get();
    ctx.real_b_norm = normalised(in.real_b, in.norm_min, in.norm_max);
    ctx.real_b_latents = fgd->encode(fgd_windows(in.real_b, fgd->info(), 30));
    ctx.gt_dynamics = m::acceleration_jerk(in.real, true);
    ctx.real_b_blinks = m::blink_stats(in.real_b);
    ctx.real_b_au = m::au_activation(in.real_b);
    {
      const auto norm = normalised(in.real, in.norm_min, in.norm_max);
      std::vector<std::vector<m::Window>> w;
      std::size_t with = 0;
      for (const auto& s : norm) {
        w.push_back(m::extract_windows(s, kWindow, 30));
        with += w.back().empty() ? 0 : 1;
      }
      ctx.gt_diversity = with >= 2 ? m::diversity_across(w, 1000, a.seed + 41) : std::nan("");
      ctx.gt_l1div = m::l1div(norm);
    }

    json pairing;
    conds.push_back(gt_condition(in));
    conds.push_back(mismatched_condition(in, a.seed, pairing));
    conds.push_back(mean_pose_condition(in));
    for (auto& c : model_conds) conds.push_back(std::move(c));
    for (std::size_t i = 0; i < conds.size(); ++i) {
      say("condition " + std::to_string(i + 1) + "/" + std::to_string(conds.size()) + ": " + conds[i].name);
      compute_metrics(conds[i], ctx, plots);
    }

    report["behave"] = std::string("behave ") + kVersion + " (git " + kGitRevision + ")";
    report["spec"] = "evaluation.md";
    report["seed"] = a.seed;
    report["inputs"] = {{"real", in.real_paths}, {"audio", in.audio_paths}, {"names", in.names},
                        {"frames", m::count_valid(in.real)}, {"invalid_frames", in.invalid_counts},
                        {"train_real", a.train_real}};
    report["halves"] = {{"rule", in.halves_rule}, {"A", in.a_names}, {"B", in.b_names}};
    report["mismatch_pairing"] = pairing;
    report["normalisation"] = in.norm_source;
    report["mean_pose"] = in.mean_pose_source;
    report["max_frames"] = a.max_frames;
    const core::FgdInfo& fi = fgd->info();
    report["fgd_encoder"] = {{"sha256", fgd->hash()}, {"trained_on", fi.trained_on}, {"windows", fi.windows},
                             {"epochs", fi.epochs}, {"final_loss", fi.final_loss}, {"seed", fi.seed}};
    json cj = json::array();
    for (const auto& c : conds) cj.push_back({{"name", c.name}, {"kind", c.kind}, {"source", c.source}, {"metrics", c.metrics}});
    report["conditions"] = cj;
    report["warnings"] = in.warnings;
  } catch (const EvalError& e) {
    std::fprintf(stderr, "behave evaluate: %s\n", e.what());
    return 1;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave evaluate: %s\n", e.what());
    return 1;
  } catch (const core::BundleError& e) {
    std::fprintf(stderr, "behave evaluate: %s\n", e.what());
    return 1;
  }

  // Curves of the first test file for the report: real against each model condition.
  std::vector<CurveSet> curves;
  for (const auto& c : conds) {
    if (c.kind == "gt_mismatched") continue;
    CurveSet cs;
    cs.name = c.name;
    cs.seq = c.out[0];
    curves.push_back(std::move(cs));
  }
  std::string err;
  if (!write_report(a.output, report, plots, curves, in.names[0], err)) {
    std::fprintf(stderr, "behave evaluate: %s\n", err.c_str());
    return 1;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!a.quiet) {
    std::printf("behave evaluate: %zu test file(s), %zu condition(s) -> %s/index.html, report.json (%.1f s)\n", in.real.size(),
                conds.size(), a.output.c_str(), secs);
    std::printf("  %-16s %10s %10s %8s %8s %8s\n", "condition", "KDE fwd", "FGD", "CCC", "H(head)", "BA(head)");
    for (const auto& c : conds) {
      const json& M = c.metrics;
      auto f = [](const json& v, const char* fmt) {
        char b[32];
        if (v.is_number()) std::snprintf(b, sizeof b, fmt, v.get<double>());
        else std::snprintf(b, sizeof b, "n/a");
        return std::string(b);
      };
      std::printf("  %-16s %10s %10s %8s %8s %8s\n", c.name.c_str(), f(M["kde"]["normalised"]["forward"]["mean"], "%.2f").c_str(),
                  f(M["fgd"]["value"], "%.3f").c_str(), f(M["agreement"]["mean_ccc"], "%.3f").c_str(),
                  f(M["velocity_hellinger"]["head"]["hellinger"], "%.3f").c_str(),
                  f(M["beat_alignment"].value("head", json::object()).value("over_motion_beats", json()), "%.3f").c_str());
    }
  }
  return 0;
}

}  // namespace

void add_evaluate_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<EvaluateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "evaluate",
      "Compare generated behaviour with real behaviour (evaluation.md): KDE log-likelihood, PCA, FGD, acceleration and jerk, "
      "velocity-histogram Hellinger distance, beat alignment, CCC/RMSE, blink and AU statistics, diversity; under the control "
      "conditions GT, GT-mismatched and mean pose beside each generated set. Writes report.json, channels.csv, SVG plots and "
      "index.html.");
  cmd->add_option("--real", a->real, "Real behaviour: an OpenFace 2.x CSV or a directory of them (the test files)")->required();
  cmd->add_option("--generated", a->generated,
                  "Generated behaviour for the same files: a CSV or a directory, matched to the real files by name (NAME.csv or "
                  "NAME.<anything>.csv); LABEL=PATH names the condition; repeat for several models")
      ->required();
  cmd->add_option("--audio", a->audio, "The test files' audio (a file, or a directory with NAME.wav): enables beat alignment");
  cmd->add_option("--model", a->model, "A bundle whose min-max scaling defines the normalised units (else fitted on the real frames)");
  cmd->add_option("--train-real", a->train_real,
                  "Real training-split CSVs: the mean pose and the FGD autoencoder come from them (else from the test files)");
  cmd->add_option("--fgd-encoder", a->fgd_encoder,
                  "FGD autoencoder directory: loaded if it exists, else trained and saved there (default: REPORT_DIR/fgd-encoder)");
  cmd->add_option("-o,--output", a->output, "Report directory (created)")->required();
  cmd->add_option("--max-frames", a->max_frames, "Frames per set for KDE and PCA (seeded subsample)")
      ->check(CLI::Range(std::size_t{100}, std::size_t{1000000}))
      ->default_val(4000);
  cmd->add_option("--fgd-epochs", a->fgd_epochs, "Training epochs of the FGD autoencoder (at least)")->check(CLI::Range(1, 10000))->default_val(1);
  cmd->add_option("--fgd-min-steps", a->fgd_min_steps, "Optimiser steps of the FGD autoencoder at least (more epochs on few windows)")
      ->check(CLI::Range(0, 1000000))
      ->default_val(1500);
  cmd->add_option("--seed", a->seed, "Seed of every random choice (subsampling, pairing, autoencoder)")->default_val(1);
  cmd->add_flag("-q,--quiet", a->quiet, "No progress and no summary");
  cmd->footer(
      "Example:\n  behave evaluate --real test/openface --generated aed=out/aed --audio test/wav -o report\n\n"
      "Exit status: 0 on success, 1 when an input cannot be used (the message names the file and the problem), 2 on a usage "
      "error.");
  cmd->callback([a, &exit_code] { exit_code = run_evaluate(*a); });
}

}  // namespace behave::tools
