// What the rule generators share (rules.cpp: the speaking teacher; listener.cpp: listening and
// idle): constants, the smooth random processes, envelopes, saccade profiles and the gaze vectors
// of OpenFace. Private to core/rules.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "behave/core/behaviour.hpp"
#include "behave/core/rng.hpp"

namespace behave::core::rules_kit {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Output channel indices (channels.hpp order).
namespace ch {
constexpr int kGaze0 = 0, kGaze1 = 3, kGazeAngleX = 6, kGazeAngleY = 7;
constexpr int kRx = 8, kRy = 9, kRz = 10;
constexpr int kAU01 = 11, kAU02 = 12, kAU04 = 13, kAU05 = 14, kAU06 = 15, kAU07 = 16, kAU09 = 17,
              kAU10 = 18, kAU12 = 19, kAU14 = 20, kAU15 = 21, kAU17 = 22, kAU20 = 23, kAU23 = 24,
              kAU25 = 25, kAU26 = 26, kAU45 = 27;
}  // namespace ch

// Vergence: each eye turns in by kHalfVergenceRad (eyes 64 mm apart fixating at ~0.8 m:
// atan(0.032/0.8) = 0.04 rad), symmetrically about the mean direction, so the mean vector keeps
// the gaze angles exactly.
constexpr double kHalfVergenceRad = 0.04;

inline double clampd(double x, double lo, double hi) { return std::min(std::max(x, lo), hi); }
inline double one_pole(double dt, double tau) { return tau > 0 ? 1.0 - std::exp(-dt / tau) : 1.0; }

// The cascade OU(T1) → one-pole low-pass(T2), exact AR(1) discretisation; the OU's innovation is
// scaled so that the output has exactly the requested stationary std (discrete-time formula).
class Smooth2 {
 public:
  Smooth2() = default;
  Smooth2(double mean, double out_std, double t1, double t2, double dt, Rng& rng) : mu_(mean) {
    const double p1 = std::exp(-dt / t1);
    p2_ = t2 > 0 ? std::exp(-dt / t2) : 0.0;
    a1_ = 1.0 - p1;
    a2_ = 1.0 - p2_;
    // var(y) = a2² var(x) (1 + p1 p2) / ((1 − p1 p2)(1 − p2²)) for y_t = p2 y_{t−1} + a2 x_t.
    const double gain = a2_ * a2_ * (1.0 + p1 * p2_) / ((1.0 - p1 * p2_) * (1.0 - p2_ * p2_));
    const double x_std = out_std / std::sqrt(gain);
    b1_ = x_std * std::sqrt(1.0 - p1 * p1);
    x_ = mu_ + x_std * rng.normal();
    y_ = x_;
    // Warm up to the stationary state (deterministic: same draws every time).
    const int warm = static_cast<int>(std::ceil(4.0 * (t1 + t2) / dt)) + 2;
    for (int i = 0; i < warm; ++i) step(rng);
  }
  double step(Rng& rng) {
    x_ += a1_ * (mu_ - x_) + b1_ * rng.normal();
    y_ = p2_ * y_ + a2_ * x_;
    return y_;
  }

 private:
  double mu_ = 0, p2_ = 0, a1_ = 0, a2_ = 1, b1_ = 0, x_ = 0, y_ = 0;
};

// Standard normal pdf and cdf.
inline double npdf(double z) { return std::exp(-0.5 * z * z) / std::sqrt(2.0 * kPi); }
inline double ncdf(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

// Latent N(mu, sigma²) whose rectification max(0, X) has the given mean and std.
struct Latent {
  double mu, sigma, p_pos;
};
inline Latent solve_rectified(double mean, double sd) {
  // With a = mu/sigma: E[Y]/sigma = a Φ(a) + φ(a), E[Y²]/sigma² = (a² + 1) Φ(a) + a φ(a);
  // std/mean decreases monotonically in a. Bisection on a.
  auto ratio = [](double a) {
    const double g1 = a * ncdf(a) + npdf(a);
    const double g2 = (a * a + 1.0) * ncdf(a) + a * npdf(a);
    return std::sqrt(std::max(g2 - g1 * g1, 0.0)) / g1;
  };
  const double target = sd / mean;
  double lo = -4.0, hi = 6.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (ratio(mid) > target) lo = mid; else hi = mid;
  }
  const double a = 0.5 * (lo + hi);
  const double sigma = mean / (a * ncdf(a) + npdf(a));
  return {a * sigma, sigma, ncdf(a)};
}

// A raised-cosine rise / hold / raised-cosine fall envelope starting at t0.
struct Bump {
  double t0 = 0, rise = 0.1, hold = 0, fall = 0.1, amp = 0;
  int target = 0;  // meaning depends on the list that holds it
  double end() const { return t0 + rise + hold + fall; }
  double at(double t) const {
    const double u = t - t0;
    if (u <= 0) return 0.0;
    if (u < rise) return amp * 0.5 * (1.0 - std::cos(kPi * u / rise));
    if (u < rise + hold) return amp;
    const double v = u - rise - hold;
    if (v < fall) return amp * 0.5 * (1.0 + std::cos(kPi * v / fall));
    return 0.0;
  }
};

inline double bump_sum(const std::vector<Bump>& bumps, double t, int target) {
  double s = 0.0;
  for (const auto& b : bumps)
    if (b.target == target) s += b.at(t);
  return s;
}
inline void prune(std::vector<Bump>& bumps, double t) {
  bumps.erase(std::remove_if(bumps.begin(), bumps.end(), [t](const Bump& b) { return b.end() < t; }),
              bumps.end());
}

inline double minimum_jerk(double s) {
  s = clampd(s, 0.0, 1.0);
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
}


// ---- Shared motion primitives of the rule generators ----------------------------------------------
// A saccade (main sequence: Bahill et al. 1975; Carpenter 1988, duration 21 ms + 2.2 ms/deg) with
// a minimum-jerk profile, from where the eyes are to (x, y), rad, starting within the frame at t.
struct Saccade {
  static constexpr double kBaseS = 0.021, kPerDegS = 0.0022;
  double t0 = -kInf, dur = 0.03, x0 = 0, y0 = 0, tx = 0, ty = 0;
  double pos(double t, bool x_axis) const {
    const double s = minimum_jerk((t - t0) / dur);
    return x_axis ? x0 + (tx - x0) * s : y0 + (ty - y0) * s;
  }
  // Returns the amplitude in degrees.
  double start(double t, double dt, double x, double y, Rng& r) {
    const double px = pos(t, true), py = pos(t, false);
    const double amp_deg = std::hypot(x - px, y - py) / kDeg;
    x0 = px;
    y0 = py;
    t0 = t + r.uniform(0.0, dt);
    dur = kBaseS + kPerDegS * amp_deg;
    tx = x;
    ty = y;
    return amp_deg;
  }
};

// The teacher's blink (rules.cpp, "Blink shape"): raised-cosine closing 0.07-0.12 s, opening
// 0.14-0.26 s, peak 1.7 × lognormal(0, 0.3) in [1.1, 3.2], 6 % long (a hold of 0.15-0.5 s),
// starting within the frame at t.
constexpr double kLongBlinkP = 0.06, kBlinkPeakMedian = 1.7;
inline Bump blink_bump(double t, double dt, Rng& r) {
  Bump b;
  b.t0 = t + r.uniform(0.0, dt);  // sub-frame onset
  b.rise = r.uniform(0.07, 0.12);
  b.fall = r.uniform(0.14, 0.26);
  b.hold = r.chance(kLongBlinkP) ? r.uniform(0.15, 0.5) : 0.0;
  b.amp = clampd(r.lognormal(kBlinkPeakMedian, 0.3), 1.1, 3.2);
  return b;
}
// A Gamma(shape, mean/shape) interval (a renewal clock's next blink).
inline double gamma_interval(double mean, int shape, Rng& r) {
  double g = 0;
  for (int k = 0; k < shape; ++k) g -= std::log(r.uniform());
  return mean / shape * g;
}

// The six gaze vector components and the two angles of `out` from the gaze angles (gx, gy), rad.
inline void set_gaze(BehaviourVec& out, double gx, double gy) {
  using namespace ch;
  // Gaze vectors: mean direction m ∝ (tan gx, tan gy, −1); each eye rotated in by the half
  // vergence about the vertical through m (h ⟂ m in the x–z plane), so e0 + e1 ∥ m.
  double mx = std::tan(gx), my = std::tan(gy), mz = -1.0;
  const double mn = std::sqrt(mx * mx + my * my + mz * mz);
  mx /= mn;
  my /= mn;
  mz /= mn;
  double hx = -mz, hz = mx;
  const double hn = std::hypot(hx, hz);
  hx /= hn;
  hz /= hn;
  const double dv = std::tan(kHalfVergenceRad);
  double e[2][3];
  for (int eye = 0; eye < 2; ++eye) {
    const double sgn = eye == 0 ? 1.0 : -1.0;  // eye 0 = face's right eye, image left: turns to +x
    double ex = mx + sgn * dv * hx, ey = my, ez = mz + sgn * dv * hz;
    const double en = std::sqrt(ex * ex + ey * ey + ez * ez);
    e[eye][0] = ex / en;
    e[eye][1] = ey / en;
    e[eye][2] = ez / en;
  }
  for (int k = 0; k < 3; ++k) {
    out[static_cast<std::size_t>(kGaze0 + k)] = static_cast<float>(e[0][k]);
    out[static_cast<std::size_t>(kGaze1 + k)] = static_cast<float>(e[1][k]);
  }
  // Angles as OpenFace computes them from the mean of the two (output) vectors.
  const double sx = double(out[kGaze0]) + double(out[kGaze1]);
  const double sy = double(out[kGaze0 + 1]) + double(out[kGaze1 + 1]);
  const double sz = double(out[kGaze0 + 2]) + double(out[kGaze1 + 2]);
  out[kGazeAngleX] = static_cast<float>(std::atan2(sx, -sz));
  out[kGazeAngleY] = static_cast<float>(std::atan2(sy, -sz));
}

}  // namespace behave::core::rules_kit
