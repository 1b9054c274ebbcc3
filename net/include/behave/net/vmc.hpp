// VMC protocol, Performer → Marionette, over OSC/UDP (protocols.md §6): an OSC 1.0 encoder, the
// frame → messages mapping (head and eye bones, AU → ARKit or VRM 0.x blendshapes) and VmcSink,
// which sends one bundle per frame (split above vmc.max_datagram, Apply last) to vmc.target.
//
// Per frame, in this order:
//   /VMC/Ext/OK ,i 1
//   /VMC/Ext/T ,f t                      t = the sink's output clock: n/30 for its n-th frame (from
//                                        0, neutral frames included, never reset)
//   /VMC/Ext/Bone/Pos ,sfffffff Head …   then LeftEye, RightEye (eyes = bones | both)
//   /VMC/Ext/Blend/Val ,sf <shape> <w>   per shape of the AU map (first-appearance order; a shape
//                                        named by several entries gets the largest w), then
//                                        eyeLook* (ARKit) or Look* (vrm0) when eyes = blendshapes | both
//   /VMC/Ext/Blend/Apply
// Values are first canonicalised as core::canonical_values (AU_r clamped to 0–5, gaze renormalised).
//
// Thread safety: the free functions are pure. VmcSink owns one thread, which owns the UDP socket
// (synchronous sends on a non-blocking socket; errors counted, never thrown). push() may be called
// from any thread and never waits for I/O (a mutex held for a push_back; oldest frame dropped when
// the queue is full). Like GretaZmqPublisher, the sink sends neutral frames at 30 fps once no source
// frame came for idle_after_s (67 ms), so the caller does no idle pacing.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "behave/core/formats.hpp"

namespace spdlog {
class logger;
}

namespace behave::net {

// ---- OSC 1.0 ----

using OscArg = std::variant<std::int32_t, float, std::string>;  // tags i, f, s
struct OscMessage {
  std::string address;
  std::vector<OscArg> args;
  bool operator==(const OscMessage&) const = default;
};

// Address, type tags (",sf"…), arguments: strings NUL-terminated and padded to 4 bytes,
// int32/float32 big-endian.
std::vector<std::uint8_t> encode_osc(const OscMessage& m);
// "#bundle\0", 8-byte time tag (1 = immediately), then each element prefixed by its int32 size.
std::vector<std::uint8_t> encode_osc_bundle(const std::vector<std::vector<std::uint8_t>>& elements,
                                            std::uint64_t timetag = 1);

// ---- Rotations (§6) ----

struct Quaternion {
  double x = 0, y = 0, z = 0, w = 1;
};
// q = qx(rx) ⊗ qy(ry) ⊗ qz(rz), qa(θ) = (axis·sin θ/2, cos θ/2), Hamilton product, normalised, w ≥ 0.
Quaternion head_quaternion(double rx, double ry, double rz);

struct EyeRotation {
  double yaw = 0;    // θ = atan2(e.x, e.z) clamped to ±0.5 rad (> 0: towards the avatar's own right)
  double pitch = 0;  // φ = atan2(−e.y, √(e.x² + e.z²)) clamped to ±0.4 rad (> 0: down)
  Quaternion q;      // qy(θ) ⊗ qx(φ), normalised, w ≥ 0
};
// d = −gaze (camera frame), e = Rᵀd with R = Rx(rx)·Ry(ry)·Rz(rz).
EyeRotation eye_rotation(const std::array<double, 3>& gaze, double rx, double ry, double rz);

// ---- Mapping ----

enum class VmcEyes { bones, blendshapes, both };  // vmc.eyes
enum class VmcBlendshapeSet { arkit, vrm0 };      // vmc.blendshape_set

struct VmcAuTarget {
  std::string au;     // "AU01" … "AU45" (one of the 17 output AUs)
  std::string shape;  // blendshape name: printable ASCII without spaces, 1-64 bytes
  double gain = 1.0;  // w = clamp(gain·AU_r/5, 0, 1); 0-100
  bool operator==(const VmcAuTarget&) const = default;
};
// §6's table (32 ARKit shapes) or the VRM 0.x presets (Blink, A, Joy, Angry, Sorrow).
const std::vector<VmcAuTarget>& default_vmc_au_map(VmcBlendshapeSet set);
// The 17 AU names of au_map: AU01 … AU45 (channels.hpp without "_r").
const std::vector<std::string>& vmc_au_names();

struct VmcConfig {
  bool enabled = false;                    // vmc.enabled (the daemon's switch)
  std::string target = "127.0.0.1:39539";  // vmc.target
  std::array<double, 3> head_pos{0.0, 0.09, 0.0};  // vmc.bone_pos.<Bone>, m
  std::array<double, 3> left_eye_pos{-0.03, 0.07, 0.05};
  std::array<double, 3> right_eye_pos{0.03, 0.07, 0.05};
  VmcEyes eyes = VmcEyes::bones;
  VmcBlendshapeSet blendshape_set = VmcBlendshapeSet::arkit;
  // vmc.au_map, AU by AU in channel order, with blendshape_set arkit (vrm0 uses its presets).
  std::vector<VmcAuTarget> au_map = default_vmc_au_map(VmcBlendshapeSet::arkit);
  bool bundle = true;               // vmc.bundle; false = one bare message per datagram
  std::size_t max_datagram = 1400;  // vmc.max_datagram
  double idle_after_s = 0.067;
  double fps = 30;                  // output clock and neutral frame rate
  std::size_t queue_frames = 64;
  bool operator==(const VmcConfig&) const = default;
};

// "" when valid, else key, value and rule, e.g. `vmc.au_map[3].au = "AU28": not an output AU`.
[[nodiscard]] std::string validate(const VmcConfig& c);

// The messages of one frame (order above). Throws std::invalid_argument on a non-finite value.
std::vector<OscMessage> vmc_messages(const std::array<float, core::kNumOutputs>& v, double t, const VmcConfig& c);
// Datagrams for them: bundles of at most max_datagram bytes (greedy, in order, so Apply is in the
// last), or one bare message each when !c.bundle.
std::vector<std::vector<std::uint8_t>> vmc_datagrams(const std::vector<OscMessage>& msgs, const VmcConfig& c);

struct VmcCounters {
  std::uint64_t frames = 0;       // source frames sent
  std::uint64_t neutral = 0;      // neutral frames sent
  std::uint64_t datagrams = 0;    // datagrams handed to the kernel
  std::uint64_t send_failed = 0;  // send errors (EAGAIN included)
  std::uint64_t queue_dropped = 0;
  std::uint64_t bad_frames = 0;   // non-finite frames, not sent
};

class VmcSink {
 public:
  // Validates (std::invalid_argument naming the key), resolves the target once, opens the socket
  // and starts the thread. `log` (default: a logger without sinks, "net.vmc") gets rate-limited
  // warnings.
  explicit VmcSink(const VmcConfig& cfg, std::shared_ptr<spdlog::logger> log = nullptr);
  ~VmcSink();  // stop()
  VmcSink(const VmcSink&) = delete;
  VmcSink& operator=(const VmcSink&) = delete;

  void push(const core::BehaviourFrame& f);  // any thread, never blocks on I/O
  void stop();                               // joins the thread; idempotent
  VmcCounters counters() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::net
