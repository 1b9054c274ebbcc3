// Expressivity (style.hpp).
#include "behave/core/style.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "behave/core/rng.hpp"
#include "behave/core/rules.hpp"

namespace behave::core {
namespace {

constexpr double kRampS = 0.3;        // a new style is reached in 0.3 s (conversation.md: transitions ≈300 ms)
constexpr double kTmpSlowTauS = 0.25;  // TMP < 0: τ = 0.25·|TMP| s
constexpr double kTmpLeadTauS = 0.1, kTmpLeadGain = 1.5;
constexpr double kFldTauS = 0.05, kFldJerkGain = 2.0;
constexpr double kOacBaselineS = 1.0;
constexpr double kThetaHead = 0.05, kThetaGaze = 0.07, kThetaAu = 1.0;
constexpr float kBlinkThreshold = 1.0f;   // OpenFace's AU45 blink threshold (behaviour-statistics.md)

enum class Group { head, gaze, eyebrows, mouth, face };

// The tracks: pose 8-10, gaze angles 6-7, the two eyes' angles (from the vectors), AUs but AU45.
struct Track {
  Group g;
  double theta;
  double lp_tmp = 0, lp_lead = 0, lp_f1 = 0, lp_f2 = 0, lp_hf = 0, base = 0;
};

double alpha(double tau) { return tau > 0 ? 1.0 - std::exp(-1.0 / (kFps * tau)) : 1.0; }

}  // namespace

const std::vector<StyleField>& style_fields() {
  static const std::vector<StyleField> f{
      {"oac", &Style::oac, -1, 1, "overall activation: how much and how often movements occur"},
      {"spc", &Style::spc, -1, 1, "spatial extent: amplitude around the neutral pose, x2^spc"},
      {"tmp", &Style::tmp, -1, 1, "temporal extent: speed of movements (< 0 slower, > 0 quicker)"},
      {"fld", &Style::fld, -1, 1, "fluidity: > 0 smoother (less jerk), < 0 jerkier"},
      {"pwr", &Style::pwr, -1, 1, "power: > 0 sharper peaks, < 0 softer"},
      {"rep", &Style::rep, -1, 1, "repetition: how often a back-channel nod repeats"},
      {"head", &Style::head, 0, 2, "gain of head rotation (0 = still, facing the partner)"},
      {"gaze", &Style::gaze, 0, 2, "gain of gaze (0 = on the partner)"},
      {"eyebrows", &Style::eyebrows, 0, 2, "gain of AU01, AU02, AU04"},
      {"mouth", &Style::mouth, 0, 2, "gain of the mouth AUs (AU10-AU26)"},
      {"blink", &Style::blink, 0, 2, "gain of the blink rate (0 = no blinks)"},
  };
  return f;
}

Style style_from_json(const nlohmann::json& j, const Style& base, const std::string& where,
                      const std::vector<std::string>& skip) {
  if (!j.is_object()) throw std::invalid_argument(where + ": must be an object of style fields");
  Style s = base;
  for (const auto& item : j.items()) {
    const std::string& key = item.key();  // a name, not a structured binding: lambdas capture it
    const nlohmann::json& val = item.value();
    if (std::find(skip.begin(), skip.end(), key) != skip.end()) continue;
    const auto& fs = style_fields();
    const auto it = std::find_if(fs.begin(), fs.end(), [&](const StyleField& f) { return key == f.name; });
    if (it == fs.end()) {
      std::string allowed;
      for (const auto& f : fs) allowed += (allowed.empty() ? "" : ", ") + std::string(f.name);
      throw std::invalid_argument(where + "." + key.substr(0, 40) + ": unknown style field (allowed: " + allowed + ")");
    }
    char range[64];
    std::snprintf(range, sizeof range, "a number %g to %g", it->lo, it->hi);
    if (!val.is_number()) throw std::invalid_argument(where + "." + key + " = " + val.dump().substr(0, 40) + ": must be " + range);
    const double v = val.get<double>();
    if (!std::isfinite(v) || v < it->lo || v > it->hi)
      throw std::invalid_argument(where + "." + key + " = " + val.dump().substr(0, 40) + ": must be " + range);
    s.*(it->member) = v;
  }
  return s;
}

std::string style_json(const Style& s) {
  std::string out = "{";
  for (const auto& f : style_fields()) {
    char b[48];
    std::snprintf(b, sizeof b, "%.6g", s.*(f.member));
    if (out.size() > 1) out += ',';
    out += '"';
    out += f.name;
    out += "\":";
    out += b;
  }
  return out + "}";
}

struct StyleFilter::Impl {
  Style target, current, from;
  int ramp_frame = 0, ramp_frames = 0;
  std::vector<Track> tracks;
  bool warm = false;
  Rng rng;
  // Blinks of the source (speaking): the one being kept or dropped, and the added ones.
  bool in_blink = false, dropping = false;
  float hold_au45 = 0;
  double extra_clock = 0, extra_target = 3.0;
  int extra_frames = -1;  // frames into an added blink, -1 = none

  Impl(const Style& s, std::uint64_t seed) : target(s), current(s), from(s), rng(mix_seed(seed, 0x5354594cULL)) {
    for (int i = 0; i < 3; ++i) tracks.push_back({Group::head, kThetaHead});
    for (int i = 0; i < 6; ++i) tracks.push_back({Group::gaze, kThetaGaze});  // angles x, y; eye 0 x, y; eye 1 x, y
    for (int i = 0; i < 3; ++i) tracks.push_back({Group::eyebrows, kThetaAu});  // AU01, AU02, AU04
    for (int i = 0; i < 4; ++i) tracks.push_back({Group::face, kThetaAu});      // AU05, AU06, AU07, AU09
    for (int i = 0; i < 9; ++i) tracks.push_back({Group::mouth, kThetaAu});     // AU10 … AU26
  }

  static int channel_of(std::size_t track) {  // channel index, or −1…−4 for the eye angles
    if (track < 3) return 8 + static_cast<int>(track);
    if (track < 5) return 6 + static_cast<int>(track - 3);
    if (track < 9) return -1 - static_cast<int>(track - 5);
    return 11 + static_cast<int>(track - 9);  // AU01 (11) … AU26 (26)
  }

  double gain(Group g) const {
    switch (g) {
      case Group::head: return current.head;
      case Group::gaze: return current.gaze;
      case Group::eyebrows: return current.eyebrows;
      case Group::mouth: return current.mouth;
      case Group::face: return 1.0;
    }
    return 1.0;
  }

  void step_ramp() {
    if (ramp_frame >= ramp_frames) {
      current = target;
      return;
    }
    ++ramp_frame;
    const double u = static_cast<double>(ramp_frame) / ramp_frames;
    for (const auto& f : style_fields()) current.*(f.member) = from.*(f.member) + (target.*(f.member) - from.*(f.member)) * u;
    if (ramp_frame >= ramp_frames) current = target;
  }

  double filter(Track& tr, double d) {
    const Style& s = current;
    if (s.tmp < 0) {
      tr.lp_tmp += (d - tr.lp_tmp) * alpha(kTmpSlowTauS * -s.tmp);
      d = tr.lp_tmp;
    } else {
      tr.lp_tmp = d;
    }
    tr.lp_lead += (d - tr.lp_lead) * alpha(kTmpLeadTauS);
    if (s.tmp > 0) d += kTmpLeadGain * s.tmp * (d - tr.lp_lead);
    if (s.fld > 0) {
      const double a = alpha(kFldTauS * s.fld);
      tr.lp_f1 += (d - tr.lp_f1) * a;
      tr.lp_f2 += (tr.lp_f1 - tr.lp_f2) * a;
      d = tr.lp_f2;
    } else {
      tr.lp_f1 = tr.lp_f2 = d;
    }
    tr.lp_hf += (d - tr.lp_hf) * alpha(1.0 / kFps);
    if (s.fld < 0) d += kFldJerkGain * -s.fld * (d - tr.lp_hf);
    tr.base += (d - tr.base) * alpha(kOacBaselineS);
    if (s.oac != 0) d = tr.base + (d - tr.base) * std::exp2(0.5 * s.oac);
    if (s.pwr != 0) {
      const double e = std::exp2(0.5 * s.pwr);
      d = (d < 0 ? -1.0 : 1.0) * tr.theta * std::pow(std::abs(d) / tr.theta, e);
    }
    return d * std::exp2(s.spc) * gain(tr.g);
  }

  // Keeps the tracks' states on the input while the style is neutral, so that a change starts
  // from where the face is.
  void follow(Track& tr, double d) { tr.lp_tmp = tr.lp_lead = tr.lp_f1 = tr.lp_f2 = tr.lp_hf = tr.base = d; }

  float blinks(float au45, bool speaking) {
    const double g = current.blink;
    if (g <= 0) {
      in_blink = dropping = false;
      return 0.0f;
    }
    if (!speaking) {
      in_blink = dropping = false;
      return au45;
    }
    float out = au45;
    if (g < 1) {
      if (!in_blink && au45 > kBlinkThreshold) {
        in_blink = true;
        dropping = !rng.chance(g);
        hold_au45 = au45;
      } else if (in_blink && au45 <= kBlinkThreshold) {
        in_blink = dropping = false;
      }
      if (dropping) out = std::min(au45, std::min(hold_au45, kBlinkThreshold - 0.05f));
    } else if (g > 1) {
      // Added blinks: a renewal clock at (g − 1)·20/min, each the teacher's median blink
      // (raised cosine closing 3 frames, opening 6, peak 1.7).
      extra_clock += 1.0 / kFps;
      if (extra_frames < 0 && extra_clock >= extra_target) {
        extra_frames = 0;
        extra_clock = 0;
        extra_target = -std::log(rng.uniform()) * 60.0 / ((g - 1) * RulesOptions{}.blink_rate_per_min);
      }
      if (extra_frames >= 0) {
        const int f = extra_frames++;
        const double v = f < 3 ? 0.5 * (1 - std::cos(3.14159265358979 * (f + 1) / 3.0))
                               : 0.5 * (1 + std::cos(3.14159265358979 * (f - 2) / 6.0));
        out = std::max(out, static_cast<float>(1.7 * v));
        if (f >= 8) extra_frames = -1;
      }
    }
    return out;
  }

  BehaviourVec apply(const BehaviourVec& x, bool speaking) {
    step_ramp();
    const BehaviourVec n = neutral_values();
    std::array<double, 4> eye{};
    for (int e = 0; e < 2; ++e) {
      const double vx = x[std::size_t(3 * e)], vy = x[std::size_t(3 * e + 1)], vz = x[std::size_t(3 * e + 2)];
      eye[std::size_t(2 * e)] = std::atan2(vx, -vz);
      eye[std::size_t(2 * e + 1)] = std::atan2(vy, -vz);
    }
    auto input = [&](std::size_t i) -> double {
      const int c = channel_of(i);
      return c >= 0 ? double(x[std::size_t(c)]) - double(n[std::size_t(c)]) : eye[std::size_t(-1 - c)];
    };
    if (current.neutral()) {
      for (std::size_t i = 0; i < tracks.size(); ++i) follow(tracks[i], input(i));
      in_blink = dropping = false;
      return x;
    }
    if (!warm) {
      for (std::size_t i = 0; i < tracks.size(); ++i) follow(tracks[i], input(i));
      warm = true;
    }
    BehaviourVec y = x;
    std::array<double, 4> eye_out{};
    for (std::size_t i = 0; i < tracks.size(); ++i) {
      const double d = filter(tracks[i], input(i));
      const int c = channel_of(i);
      if (c >= 0) {
        double v = double(n[std::size_t(c)]) + d;
        if (c >= 11) v = std::clamp(v, 0.0, 5.0);
        else if (c >= 8) v = std::clamp(v, -3.14159265358979, 3.14159265358979);
        else v = std::clamp(v, -1.2, 1.2);
        y[std::size_t(c)] = static_cast<float>(v);
      } else {
        eye_out[std::size_t(-1 - c)] = std::clamp(d, -1.2, 1.2);
      }
    }
    for (int e = 0; e < 2; ++e) {
      const double tx = std::tan(eye_out[std::size_t(2 * e)]), ty = std::tan(eye_out[std::size_t(2 * e + 1)]);
      const double nn = std::sqrt(tx * tx + ty * ty + 1.0);
      y[std::size_t(3 * e)] = static_cast<float>(tx / nn);
      y[std::size_t(3 * e + 1)] = static_cast<float>(ty / nn);
      y[std::size_t(3 * e + 2)] = static_cast<float>(-1.0 / nn);
    }
    y[27] = blinks(x[27], speaking);
    return y;
  }
};

StyleFilter::StyleFilter(const Style& initial, std::uint64_t seed) : impl_(std::make_unique<Impl>(initial, seed)) {}
StyleFilter::~StyleFilter() = default;
StyleFilter::StyleFilter(StyleFilter&&) noexcept = default;
StyleFilter& StyleFilter::operator=(StyleFilter&&) noexcept = default;

void StyleFilter::set(const Style& s) {
  Impl& m = *impl_;
  if (s == m.target) return;
  m.from = m.current;
  m.target = s;
  m.ramp_frame = 0;
  m.ramp_frames = static_cast<int>(std::lround(kRampS * kFps));
}
const Style& StyleFilter::target() const { return impl_->target; }
const Style& StyleFilter::current() const { return impl_->current; }
BehaviourVec StyleFilter::apply(const BehaviourVec& x, bool speaking) { return impl_->apply(x, speaking); }

}  // namespace behave::core
