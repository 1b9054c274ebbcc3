#include "behave/net/vmc.hpp"

#include "behave/net/net_schema.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <spdlog/logger.h>
#include <stdexcept>
#include <thread>

#include "behave/core/channels.hpp"
#include "behave/net/udp_frames.hpp"  // parse_host_port, RateLimitedLog
#include "paced_sender.hpp"

namespace behave::net {

namespace asio = boost::asio;
using udp = asio::ip::udp;

// ---- OSC ----

namespace {

void put_u32(std::vector<std::uint8_t>& o, std::uint32_t v) {
  o.push_back(static_cast<std::uint8_t>(v >> 24));
  o.push_back(static_cast<std::uint8_t>(v >> 16));
  o.push_back(static_cast<std::uint8_t>(v >> 8));
  o.push_back(static_cast<std::uint8_t>(v));
}

void put_string(std::vector<std::uint8_t>& o, std::string_view s) {
  o.insert(o.end(), s.begin(), s.end());
  const std::size_t pad = 4 - s.size() % 4;  // at least one NUL
  o.insert(o.end(), pad, 0);
}

}  // namespace

std::vector<std::uint8_t> encode_osc(const OscMessage& m) {
  std::vector<std::uint8_t> o;
  o.reserve(64);
  put_string(o, m.address);
  std::string tags = ",";
  for (const auto& a : m.args) tags += std::holds_alternative<std::int32_t>(a) ? 'i' : std::holds_alternative<float>(a) ? 'f' : 's';
  put_string(o, tags);
  for (const auto& a : m.args) {
    if (const auto* i = std::get_if<std::int32_t>(&a)) put_u32(o, static_cast<std::uint32_t>(*i));
    else if (const auto* f = std::get_if<float>(&a)) put_u32(o, std::bit_cast<std::uint32_t>(*f));
    else put_string(o, std::get<std::string>(a));
  }
  return o;
}

std::vector<std::uint8_t> encode_osc_bundle(const std::vector<std::vector<std::uint8_t>>& elements,
                                            std::uint64_t timetag) {
  std::vector<std::uint8_t> o;
  std::size_t n = 16;
  for (const auto& e : elements) n += 4 + e.size();
  o.reserve(n);
  put_string(o, "#bundle");
  put_u32(o, static_cast<std::uint32_t>(timetag >> 32));
  put_u32(o, static_cast<std::uint32_t>(timetag));
  for (const auto& e : elements) {
    put_u32(o, static_cast<std::uint32_t>(e.size()));
    o.insert(o.end(), e.begin(), e.end());
  }
  return o;
}

// ---- Rotations ----

namespace {

Quaternion qmul(const Quaternion& a, const Quaternion& b) {
  return {a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y, a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
          a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w, a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z};
}
Quaternion qaxis(int axis, double theta) {
  const double s = std::sin(theta / 2), c = std::cos(theta / 2);
  Quaternion q{0, 0, 0, c};
  (axis == 0 ? q.x : axis == 1 ? q.y : q.z) = s;
  return q;
}
Quaternion canonical(Quaternion q) {
  const double n = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
  if (!(n > 0)) return {};
  const double k = (q.w < 0 ? -1.0 : 1.0) / n;
  return {q.x * k, q.y * k, q.z * k, q.w * k};
}

}  // namespace

Quaternion head_quaternion(double rx, double ry, double rz) {
  return canonical(qmul(qmul(qaxis(0, rx), qaxis(1, ry)), qaxis(2, rz)));
}

EyeRotation eye_rotation(const std::array<double, 3>& g, double rx, double ry, double rz) {
  const double ca = std::cos(rx), sa = std::sin(rx), cb = std::cos(ry), sb = std::sin(ry), cc = std::cos(rz),
               sc = std::sin(rz);
  // R = Rx·Ry·Rz
  const double R[3][3] = {{cb * cc, -cb * sc, sb},
                          {sa * sb * cc + ca * sc, -sa * sb * sc + ca * cc, -sa * cb},
                          {-ca * sb * cc + sa * sc, ca * sb * sc + sa * cc, ca * cb}};
  const double d[3] = {-g[0], -g[1], -g[2]};
  double e[3];
  for (int i = 0; i < 3; ++i) e[i] = R[0][i] * d[0] + R[1][i] * d[1] + R[2][i] * d[2];  // Rᵀd
  EyeRotation r;
  r.yaw = std::clamp(std::atan2(e[0], e[2]), -0.5, 0.5);
  r.pitch = std::clamp(std::atan2(-e[1], std::sqrt(e[0] * e[0] + e[2] * e[2])), -0.4, 0.4);
  r.q = canonical(qmul(qaxis(1, r.yaw), qaxis(0, r.pitch)));
  return r;
}

// ---- Mapping ----

const std::vector<std::string>& vmc_au_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& ch : core::output_channels())
      if (ch.group == core::Group::au) n.emplace_back(ch.name.substr(0, ch.name.size() - 2));  // AU01_r → AU01
    return n;
  }();
  return names;
}

const std::vector<VmcAuTarget>& default_vmc_au_map(VmcBlendshapeSet set) {
  static const std::vector<VmcAuTarget> arkit = [] {
    std::vector<VmcAuTarget> m;
    auto lr = [&](const char* au, const std::string& base, double gain) {
      m.push_back({au, base + "Left", gain});
      m.push_back({au, base + "Right", gain});
    };
    m.push_back({"AU01", "browInnerUp", 1.0});
    lr("AU02", "browOuterUp", 1.0);
    lr("AU04", "browDown", 1.0);
    lr("AU05", "eyeWide", 1.0);
    lr("AU06", "cheekSquint", 1.0);
    lr("AU07", "eyeSquint", 1.0);
    lr("AU09", "noseSneer", 1.0);
    lr("AU10", "mouthUpperUp", 1.0);
    lr("AU12", "mouthSmile", 1.0);
    lr("AU14", "mouthDimple", 1.0);
    lr("AU15", "mouthFrown", 1.0);
    m.push_back({"AU17", "mouthShrugLower", 1.0});
    m.push_back({"AU17", "mouthShrugUpper", 0.3});
    lr("AU20", "mouthStretch", 1.0);
    lr("AU23", "mouthPress", 0.5);
    lr("AU25", "mouthLowerDown", 0.3);
    m.push_back({"AU26", "jawOpen", 1.0});
    lr("AU45", "eyeBlink", 1.67);
    return m;
  }();
  static const std::vector<VmcAuTarget> vrm0 = {
      {"AU45", "Blink", 1.67}, {"AU26", "A", 1.0}, {"AU12", "Joy", 1.0}, {"AU04", "Angry", 1.0}, {"AU15", "Sorrow", 1.0}};
  return set == VmcBlendshapeSet::vrm0 ? vrm0 : arkit;
}

namespace {

const std::vector<VmcAuTarget>& effective_map(const VmcConfig& c) {
  return c.blendshape_set == VmcBlendshapeSet::arkit ? c.au_map : default_vmc_au_map(c.blendshape_set);
}

std::optional<std::size_t> au_index(const std::string& au) {
  if (au.size() != 4 || au.compare(0, 2, "AU") != 0) return std::nullopt;
  return core::output_index(au + "_r");
}

std::string num(double x) { return std::to_string(x); }

}  // namespace

std::string validate(const VmcConfig& c) {
  if (std::string e = schema_error(vmc_schema(), c); !e.empty()) return e;
  if (!(c.idle_after_s >= 0 && c.idle_after_s <= 10))
    return "vmc.idle_after_s = " + num(c.idle_after_s) + ": must be 0-10";
  if (!(c.fps >= 1 && c.fps <= 240)) return "vmc.fps = " + num(c.fps) + ": must be 1-240";
  if (c.queue_frames < 1 || c.queue_frames > 4096)
    return "vmc.queue_frames = " + std::to_string(c.queue_frames) + ": must be 1-4096";
  return {};
}

std::vector<OscMessage> vmc_messages(const std::array<float, core::kNumOutputs>& v, double t, const VmcConfig& c) {
  const auto cv = core::canonical_values(v, 0);
  const double rx = cv[8], ry = cv[9], rz = cv[10];
  std::vector<OscMessage> out;
  out.reserve(48);
  out.push_back({"/VMC/Ext/OK", {std::int32_t{1}}});
  out.push_back({"/VMC/Ext/T", {static_cast<float>(t)}});

  auto bone = [&](const char* name, const std::array<double, 3>& p, const Quaternion& q) {
    out.push_back({"/VMC/Ext/Bone/Pos",
                   {std::string(name), static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]),
                    static_cast<float>(q.x), static_cast<float>(q.y),
                    static_cast<float>(q.z), static_cast<float>(q.w)}});
  };
  const EyeRotation right = eye_rotation({cv[0], cv[1], cv[2]}, rx, ry, rz);  // gaze_0: the face's right eye
  const EyeRotation left = eye_rotation({cv[3], cv[4], cv[5]}, rx, ry, rz);   // gaze_1: its left eye
  bone("Head", c.head_pos, head_quaternion(rx, ry, rz));
  const bool eye_bones = c.eyes != VmcEyes::blendshapes, eye_shapes = c.eyes != VmcEyes::bones;
  if (eye_bones) {
    bone("LeftEye", c.left_eye_pos, left.q);
    bone("RightEye", c.right_eye_pos, right.q);
  }

  // Blendshapes: a name given by several entries keeps the largest weight, at its first position.
  std::vector<std::pair<std::string, double>> shapes;
  for (const auto& e : effective_map(c)) {
    const auto i = au_index(e.au);
    if (!i) throw std::invalid_argument("vmc: unknown AU \"" + e.au + "\"");
    const double w = std::clamp(e.gain * cv[*i] / 5.0, 0.0, 1.0);
    auto it = std::find_if(shapes.begin(), shapes.end(), [&](const auto& s) { return s.first == e.shape; });
    if (it == shapes.end()) shapes.emplace_back(e.shape, w);
    else it->second = std::max(it->second, w);
  }
  if (eye_shapes) {
    auto pos = [](double x, double lim) { return std::clamp(x / lim, 0.0, 1.0); };
    if (c.blendshape_set == VmcBlendshapeSet::arkit) {
      // yaw > 0 looks towards the avatar's own right: outwards for the right eye, inwards for the left.
      shapes.emplace_back("eyeLookDownLeft", pos(left.pitch, 0.4));
      shapes.emplace_back("eyeLookInLeft", pos(left.yaw, 0.5));
      shapes.emplace_back("eyeLookOutLeft", pos(-left.yaw, 0.5));
      shapes.emplace_back("eyeLookUpLeft", pos(-left.pitch, 0.4));
      shapes.emplace_back("eyeLookDownRight", pos(right.pitch, 0.4));
      shapes.emplace_back("eyeLookInRight", pos(-right.yaw, 0.5));
      shapes.emplace_back("eyeLookOutRight", pos(right.yaw, 0.5));
      shapes.emplace_back("eyeLookUpRight", pos(-right.pitch, 0.4));
    } else {
      const double yaw = (left.yaw + right.yaw) / 2, pitch = (left.pitch + right.pitch) / 2;
      shapes.emplace_back("LookUp", pos(-pitch, 0.4));
      shapes.emplace_back("LookDown", pos(pitch, 0.4));
      shapes.emplace_back("LookLeft", pos(-yaw, 0.5));   // the avatar's own left
      shapes.emplace_back("LookRight", pos(yaw, 0.5));
    }
  }
  for (auto& [name, w] : shapes) out.push_back({"/VMC/Ext/Blend/Val", {name, static_cast<float>(w)}});
  out.push_back({"/VMC/Ext/Blend/Apply", {}});
  return out;
}

std::vector<std::vector<std::uint8_t>> vmc_datagrams(const std::vector<OscMessage>& msgs, const VmcConfig& c) {
  std::vector<std::vector<std::uint8_t>> out;
  if (!c.bundle) {
    for (const auto& m : msgs) out.push_back(encode_osc(m));
    return out;
  }
  std::vector<std::vector<std::uint8_t>> cur;
  std::size_t size = 16;
  for (const auto& m : msgs) {
    auto e = encode_osc(m);
    if (!cur.empty() && size + 4 + e.size() > c.max_datagram) {
      out.push_back(encode_osc_bundle(cur));
      cur.clear();
      size = 16;
    }
    size += 4 + e.size();
    cur.push_back(std::move(e));
  }
  if (!cur.empty()) out.push_back(encode_osc_bundle(cur));
  return out;
}

// ---- Sink ----

struct VmcSink::Impl {
  Impl(const VmcConfig& c, std::shared_ptr<spdlog::logger> l) : cfg(c), log(std::move(l)), sock(io) {}

  VmcConfig cfg;
  std::shared_ptr<spdlog::logger> log;
  asio::io_context io;  // owns the socket; never run (synchronous sends)
  udp::socket sock;
  udp::endpoint target;

  std::uint64_t n = 0;  // output clock, sender thread only
  std::atomic<std::uint64_t> frames{0}, neutral{0}, datagrams{0}, send_failed{0}, bad_frames{0};
  RateLimitedLog send_log, frame_log;
  std::unique_ptr<PacedSender> sender;  // the last member: started last, destroyed first

  void send_frame(const std::array<float, core::kNumOutputs>& v, bool is_neutral) {
    std::vector<std::vector<std::uint8_t>> dg;
    try {
      dg = vmc_datagrams(vmc_messages(v, static_cast<double>(n) / cfg.fps, cfg), cfg);
    } catch (const std::invalid_argument& e) {
      ++bad_frames;
      if (auto msg = frame_log.pass(std::string("vmc: frame not sent: ") + e.what())) log->error(*msg);
      return;
    }
    ++n;
    for (const auto& d : dg) {
      boost::system::error_code ec;
      sock.send_to(asio::buffer(d), target, 0, ec);
      if (ec) {
        ++send_failed;
        if (auto msg = send_log.pass("vmc: send to " + cfg.target + " failed: " + ec.message())) log->warn(*msg);
      } else {
        ++datagrams;
      }
    }
    ++(is_neutral ? neutral : frames);
  }
};

VmcSink::VmcSink(const VmcConfig& cfg, std::shared_ptr<spdlog::logger> log) {
  if (std::string e = validate(cfg); !e.empty()) throw std::invalid_argument(e);
  if (!log) log = std::make_shared<spdlog::logger>("net.vmc", spdlog::sinks_init_list{});
  impl_ = std::make_unique<Impl>(cfg, std::move(log));
  auto& im = *impl_;
  std::string host;
  std::uint16_t port = 0;
  (void)parse_host_port(cfg.target, host, port);
  udp::resolver resolver(im.io);
  boost::system::error_code ec;
  const auto res = resolver.resolve(host, std::to_string(port), udp::resolver::numeric_service, ec);
  if (ec || res.empty())
    throw std::invalid_argument("vmc.target = \"" + cfg.target + "\": cannot resolve host: " +
                                (ec ? ec.message() : "no address"));
  im.target = *res.begin();
  im.sock.open(im.target.protocol(), ec);
  if (!ec) im.sock.non_blocking(true, ec);
  if (ec) throw std::runtime_error("vmc: cannot open a UDP socket: " + ec.message());
  PacedSender::Config pc;
  pc.queue_frames = static_cast<std::size_t>(cfg.queue_frames);
  pc.idle_after_s = cfg.idle_after_s;
  pc.neutral_period_s = 1.0 / cfg.fps;
  im.sender = std::make_unique<PacedSender>(
      pc, [&im](const PacedSender::Values& v, bool is_neutral) { im.send_frame(v, is_neutral); });
}

VmcSink::~VmcSink() { stop(); }

void VmcSink::push(const core::BehaviourFrame& f) { impl_->sender->push(f.v); }

void VmcSink::stop() {
  if (!impl_ || !impl_->sender) return;
  impl_->sender->stop();
  boost::system::error_code ec;
  impl_->sock.close(ec);  // after the join: the sender thread was its only user
}

VmcCounters VmcSink::counters() const {
  const auto& im = *impl_;
  return {im.frames.load(), im.neutral.load(), im.datagrams.load(), im.send_failed.load(), im.sender->dropped(),
          im.bad_frames.load()};
}

}  // namespace behave::net
