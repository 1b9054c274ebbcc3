#include "behave/config/daemon_config.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>

namespace behave::config {

using core::ObjectReader;
using core::parse_json;
using core::show_json;
using core::closest_match;

namespace {

using ojson = nlohmann::ordered_json;

// ---- enums -----------------------------------------------------------------------------------

constexpr std::array<const char*, 3> kStochastic{"none", "dropout", "noise"};
constexpr std::array<const char*, 2> kWeights{"uniform", "hann"};
constexpr std::array<const char*, 4> kFilter{"none", "one_euro", "butter2", "sg_causal"};
constexpr std::array<const char*, 2> kSmoothingMode{"causal", "none"};
constexpr std::array<const char*, 2> kBlinkMode{"midrange", "absolute"};
constexpr std::array<const char*, 4> kSourceMode{"auto", "mic", "file", "none"};
constexpr std::array<const char*, 2> kAuC{"ones", "threshold"};
constexpr std::array<const char*, 3> kEyes{"bones", "blendshapes", "both"};
constexpr std::array<const char*, 2> kBlendSet{"arkit", "vrm0"};
constexpr std::array<const char*, 5> kLogLevel{"trace", "debug", "info", "warn", "error"};
constexpr std::array<const char*, 2> kLogTarget{"stderr", "journal"};

template <class E, std::size_t N>
void read_enum_as(ObjectReader& r, const std::string& key, E& out, const std::array<const char*, N>& names) {
  std::string s = names[static_cast<std::size_t>(out)];
  r.read_enum(key, s, std::vector<std::string>(names.begin(), names.end()));
  for (std::size_t i = 0; i < N; ++i)
    if (s == names[i]) out = static_cast<E>(i);
}

// ---- value checks -------------------------------------------------------------------------------

constexpr std::size_t kMaxPath = 4096;

[[noreturn]] void fail(const std::string& path, const nlohmann::json& value, const std::string& why) {
  throw ConfigError(path + " = " + show_json(value) + ": " + why);
}

// A double as the user most likely wrote it: 10 rather than 10.0.
nlohmann::json num(double x) {
  if (std::isfinite(x) && std::floor(x) == x && std::abs(x) < 1e15) return static_cast<std::int64_t>(x);
  return x;
}

std::string fmt(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

// A number strictly between lo and hi.
void read_open(ObjectReader& r, const std::string& key, double& out, double lo, double hi, const std::string& note) {
  const nlohmann::json* v = r.get(key);
  if (!v) return;
  const std::string why = "must be a number above " + fmt(lo) + " and below " + fmt(hi) + note;
  if (!v->is_number()) fail(r.path_of(key), *v, why);
  const double x = v->get<double>();
  if (!std::isfinite(x) || !(x > lo && x < hi)) fail(r.path_of(key), *v, why);
  out = x;
}

bool valid_stream_id(const std::string& s) {
  if (s.empty() || s.size() > 32) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-';
  });
}

// RFC 6750 b64token: 1*( ALPHA / DIGIT / "-" / "." / "_" / "~" / "+" / "/" ) *"=".
bool valid_token(const std::string& s) {
  if (s.empty() || s.size() > 1024) return false;
  std::size_t i = 0;
  while (i < s.size() && (std::isalnum(static_cast<unsigned char>(s[i])) || std::string("-._~+/").find(s[i]) != std::string::npos))
    ++i;
  if (i == 0) return false;
  while (i < s.size() && s[i] == '=') ++i;
  return i == s.size();
}
const char* const kTokenRule =
    "must be 1-1024 token characters (A-Z a-z 0-9 - . _ ~ + /, then optional trailing =)";

std::string check_origin(const std::string& o) {
  const std::string form = "expected an Origin like https://example.com or http://host:8080 (scheme, host, optional port; no path)";
  std::string rest;
  if (o.rfind("http://", 0) == 0) rest = o.substr(7);
  else if (o.rfind("https://", 0) == 0) rest = o.substr(8);
  else return "the scheme must be http:// or https://; " + form;
  if (rest.find('/') != std::string::npos) return "no path or trailing '/' allowed; " + form;
  if (rest.empty()) return "no host; " + form;
  // With a port, it is host:port; without, a bare host or [IPv6].
  const bool bracketed = rest.front() == '[';
  const auto last_colon = rest.rfind(':');
  const bool has_port = bracketed ? (rest.find("]:") != std::string::npos) : last_colon != std::string::npos;
  if (has_port) return check_host_port(rest, false);
  if (bracketed) {
    if (rest.back() != ']') return "unclosed '['; " + form;
    return check_host_port(rest + ":1", false);  // validates the bracketed IPv6 address
  }
  return check_host(rest);
}

std::string check_target(const std::string& s) { return check_host_port(s, false); }
std::string check_host_port_or_zero(const std::string& s) { return check_host_port(s, true); }
std::string check_bind_host(const std::string& s) {
  const std::string why = check_host(s);
  return why.empty() ? why : why + " (expected an IPv4 or IPv6 address or a host name, e.g. 127.0.0.1, ::1, 0.0.0.0)";
}

std::string check_shape(const std::string& s) {
  if (s.empty() || s.size() > 64) return "a blend shape name must be 1-64 bytes";
  for (char c : s)
    if (c <= 0x20 || c >= 0x7f) return "a blend shape name must be printable ASCII without spaces";
  return "";
}

// Readable regular file; the reason otherwise. stat() first, so that a FIFO cannot block the open.
std::string check_readable_file(const std::string& p) {
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) return "cannot be read (" + std::error_code(errno, std::generic_category()).message() + ")";
  if (!S_ISREG(st.st_mode)) return S_ISDIR(st.st_mode) ? "is a directory, not a file" : "is not a regular file";
  std::FILE* f = std::fopen(p.c_str(), "rb");
  if (!f) return "cannot be read (" + std::error_code(errno, std::generic_category()).message() + ")";
  std::fclose(f);
  return "";
}

std::string read_token_file(const std::string& key_path, const std::string& p) {
  const nlohmann::json shown(p);
  const std::string why = check_readable_file(p);
  if (!why.empty()) fail(key_path, shown, why);
  std::ifstream in(p, std::ios::binary);
  std::string s;
  constexpr std::size_t kMax = 64 * 1024;
  s.resize(kMax + 1);
  in.read(s.data(), static_cast<std::streamsize>(s.size()));
  if (in.bad()) fail(key_path, shown, "cannot be read");
  s.resize(static_cast<std::size_t>(in.gcount()));
  if (s.size() > kMax) fail(key_path, shown, "is larger than 64 KiB: not a token file");
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ' || s.back() == '\t')) s.pop_back();
  if (s.empty()) fail(key_path, shown, "is empty (expected the token, one line)");
  if (!valid_token(s)) fail(key_path, shown, std::string("the token in the file (not shown) ") + kTokenRule);
  return s;
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool is_wildcard_host(const std::string& h) { return h == "*" || h == "0.0.0.0" || h == "::"; }

// 4, 6, or 0 for a host name or "*" (either family).
int host_family(const std::string& h) {
  if (h == "*") return 0;
  if (h.find(':') != std::string::npos) return 6;
  return std::all_of(h.begin(), h.end(), [](char ch) { return (ch >= '0' && ch <= '9') || ch == '.'; }) ? 4 : 0;
}

// Whether two TCP listeners on the same port could collide.
bool hosts_overlap(const std::string& a, const std::string& b) {
  const int fa = host_family(a), fb = host_family(b);
  const bool same_family = fa == 0 || fb == 0 || fa == fb || a == "::" || b == "::";  // "::" is dual-stack
  if (!same_family) return false;
  if (is_wildcard_host(a) || is_wildcard_host(b)) return true;
  if (is_loopback_host(a) && is_loopback_host(b)) return true;
  return lower(a) == lower(b);
}

HostPort zmq_host_port(const std::string& endpoint) {
  const std::string rest = endpoint.substr(6);  // after tcp://
  if (rest.rfind("*:", 0) == 0) return HostPort{"*", std::stoi(rest.substr(2))};
  return split_host_port(rest);
}

// ---- sections ------------------------------------------------------------------------------------

void read_inference(ObjectReader r, InferenceConfig& c) {
  read_enum_as(r, "stochastic", c.stochastic, kStochastic);
  std::int64_t seed = static_cast<std::int64_t>(c.seed);
  r.read("seed", seed, 0, std::numeric_limits<std::int64_t>::max());
  c.seed = static_cast<std::uint64_t>(seed);
  r.read("workers", c.workers, 1, 64);
  r.read("torch_threads", c.torch_threads, 1, 256);
  r.read("batch_max", c.batch_max, 1, 1024);
  r.read("lookahead_ms", c.lookahead_ms, 0, 4000);
  r.read("hop_frames", c.hop_frames, 1, kModelWindowFrames);
  read_enum_as(r, "weights", c.weights, kWeights);
  r.finish();
}

void read_filter(ObjectReader r, FilterConfig& f) {
  const std::string nyquist = " (half the " + std::to_string(kFps) + " fps frame rate)";
  read_enum_as(r, "filter", f.filter, kFilter);
  read_open(r, "cutoff_hz", f.cutoff_hz, 0.0, kFps / 2.0, nyquist);
  read_open(r, "min_cutoff_hz", f.min_cutoff_hz, 0.0, kFps / 2.0, nyquist);
  r.read("beta", f.beta, 0.0, 1000.0);
  read_open(r, "d_cutoff_hz", f.d_cutoff_hz, 0.0, kFps / 2.0, nyquist);
  r.read("window", f.window, 3, 121);
  r.read("order", f.order, 0, 120);
  r.read("delay_frames", f.delay_frames, 0, 60);
  r.finish();
  if (f.window % 2 == 0) fail(r.path_of("window"), f.window, "must be odd, 3-121");
  if (f.filter == FilterKind::sg_causal) {
    if (f.order >= f.window)
      fail(r.path_of("order"), f.order, "must be below " + r.path_of("window") + " = " + std::to_string(f.window));
    if (f.delay_frames > (f.window - 1) / 2)
      fail(r.path_of("delay_frames"), f.delay_frames,
           "must be 0-" + std::to_string((f.window - 1) / 2) + " ((window - 1) / 2 with " + r.path_of("window") +
               " = " + std::to_string(f.window) + ")");
  }
}

void read_smoothing(ObjectReader r, SmoothingConfig& c) {
  read_enum_as(r, "mode", c.mode, kSmoothingMode);
  read_filter(r.child("head"), c.head);
  read_filter(r.child("gaze"), c.gaze);
  read_filter(r.child("eyebrows"), c.eyebrows);
  read_filter(r.child("mouth"), c.mouth);
  read_filter(r.child("face"), c.face);
  ObjectReader b = r.child("blink");
  b.read("enabled", c.blink.enabled);
  read_enum_as(b, "threshold_mode", c.blink.threshold_mode, kBlinkMode);
  b.read("threshold", c.blink.threshold, 0.0, 5.0);
  b.read("refractory_frames", c.blink.refractory_frames, 0, 3000);
  b.read("peak", c.blink.peak, 0.0, 5.0);
  b.read("shoulder", c.blink.shoulder, 0.0, 5.0);
  b.finish();
  r.finish();
}

void read_source(ObjectReader r, SourceConfig& c) {
  read_enum_as(r, "mode", c.mode, kSourceMode);
  ObjectReader m = r.child("mic");
  m.read("enabled", c.mic.enabled);
  m.read_text("device", c.mic.device, 256, true);
  m.read("sample_rate", c.mic.sample_rate, 0, 192000);
  if (c.mic.sample_rate != 0 && c.mic.sample_rate < 8000)
    fail(m.path_of("sample_rate"), c.mic.sample_rate, "must be 0 (the device's default) or 8000-192000");
  m.read("reopen_backoff_s", c.mic.reopen_backoff_s, 0.1, 3600.0);
  m.read("reopen_backoff_max_s", c.mic.reopen_backoff_max_s, 0.1, 3600.0);
  m.finish();
  if (c.mic.reopen_backoff_max_s < c.mic.reopen_backoff_s)
    fail(m.path_of("reopen_backoff_max_s"), num(c.mic.reopen_backoff_max_s),
         "must be at least " + m.path_of("reopen_backoff_s") + " = " + fmt(c.mic.reopen_backoff_s));
  ObjectReader f = r.child("file");
  f.read_text("path", c.file.path, kMaxPath, true);
  f.read("loop", c.file.loop);
  f.read("paced", c.file.paced);
  f.finish();
  if (!c.file.path.empty()) {
    const std::string why = check_readable_file(c.file.path);
    if (!why.empty()) fail(f.path_of("path"), c.file.path, why);
  }
  if (c.file.loop && !c.file.paced)
    throw ConfigError(f.path_of("paced") + " = false with " + f.path_of("loop") +
                      " = true: an unpaced file would loop forever at full speed; set loop to false or paced to true");
  r.read_text("fallback_file", c.fallback_file, kMaxPath, true);
  r.finish();
  if (c.mode == SourceMode::mic && !c.mic.enabled)
    throw ConfigError(r.path_of("mode") + " = \"mic\": needs " + m.path_of("enabled") + " = true");
  if (c.mode == SourceMode::file && c.file.path.empty())
    throw ConfigError(r.path_of("mode") + " = \"file\": needs " + f.path_of("path") + " (it is empty)");
}

void read_http(ObjectReader r, HttpConfig& c) {
  r.read_checked("bind", c.bind, &check_bind_host);
  r.read("port", c.port, 0, 65535);
  if (const nlohmann::json* v = r.get("token")) {
    if (!v->is_string()) throw ConfigError(r.path_of("token") + " (value not shown): must be a string");
    c.token = v->get<std::string>();
    if (!c.token.empty() && !valid_token(c.token))
      throw ConfigError(r.path_of("token") + " (value not shown): " + kTokenRule + ", or \"\" for no token");
  }
  r.read_text("token_file", c.token_file, kMaxPath, true);
  r.read_text("web_root", c.web_root, kMaxPath, true);
  r.read("io_threads", c.io_threads, 1, 64);
  r.finish();
  if (!c.token.empty() && !c.token_file.empty())
    throw ConfigError(r.path_of("token") + " and " + r.path_of("token_file") + " are both set: use one of them");
  c.resolved_token = c.token.empty() && !c.token_file.empty() ? read_token_file(r.path_of("token_file"), c.token_file) : c.token;
}

void read_ws(ObjectReader r, WsConfig& c) {
  r.read("max_clients", c.max_clients, 1, 1024);
  r.read("max_ingest", c.max_ingest, 0, 1024);
  r.read("max_message_bytes", c.max_message_bytes, 1024, 16 * 1024 * 1024);
  r.read("max_text_bytes", c.max_text_bytes, 256, 1024 * 1024);
  r.read("ping_interval_s", c.ping_interval_s, 1.0, 3600.0);
  r.read("dead_after_s", c.dead_after_s, 2.0, 7200.0);
  r.read("ingest_idle_s", c.ingest_idle_s, 0.5, 3600.0);
  r.read("no_stream_close_s", c.no_stream_close_s, 1.0, 3600.0);
  r.read("send_queue", c.send_queue, 1, 10000);
  r.read("ingest_buffer_s", c.ingest_buffer_s, 0.5, 300.0);
  r.read_string_array("allowed_origins", c.allowed_origins, 64, &check_origin);
  r.finish();
  if (c.max_ingest > c.max_clients)
    fail(r.path_of("max_ingest"), c.max_ingest,
         "must not exceed " + r.path_of("max_clients") + " = " + std::to_string(c.max_clients) +
             " (each ingest stream is a WebSocket connection)");
  if (!(c.dead_after_s > c.ping_interval_s))
    fail(r.path_of("dead_after_s"), num(c.dead_after_s),
         "must be above " + r.path_of("ping_interval_s") + " = " + fmt(c.ping_interval_s));
}

void read_udp_out(ObjectReader r, UdpOutConfig& c) {
  r.read("enabled", c.enabled);
  r.read_string_array("targets", c.targets, 16, &check_target);
  r.finish();
  if (c.enabled && c.targets.empty())
    throw ConfigError(r.path_of("targets") + " = []: " + r.path_of("enabled") + " = true needs at least one target");
}

void read_udp_in(ObjectReader r, UdpInConfig& c) {
  r.read("enabled", c.enabled);
  r.read_checked("bind", c.bind, &check_host_port_or_zero);
  r.read("jitter_ms", c.jitter_ms, 0, 1000);
  r.read("max_gap_s", c.max_gap_s, 0.05, 60.0);
  r.read("idle_s", c.idle_s, 0.1, 3600.0);
  r.read("max_streams", c.max_streams, 1, 256);
  r.finish();
  const double jitter_s = c.jitter_ms / 1000.0;
  const std::string j = r.path_of("jitter_ms") + " = " + std::to_string(c.jitter_ms);
  if (!(c.max_gap_s > jitter_s)) fail(r.path_of("max_gap_s"), num(c.max_gap_s), "must be longer than " + j + " ms");
  if (!(c.idle_s > jitter_s)) fail(r.path_of("idle_s"), num(c.idle_s), "must be longer than " + j + " ms");
}

void read_greta(ObjectReader r, GretaConfig& c) {
  ObjectReader z = r.child("zmq");
  z.read("enabled", c.zmq.enabled);
  z.read_checked("endpoint", c.zmq.endpoint, &check_zmq_tcp_endpoint);
  z.read("header_interval_s", c.zmq.header_interval_s, 0.1, 60.0);
  read_enum_as(z, "au_c", c.zmq.au_c, kAuC);
  z.read("invert_gaze_y", c.zmq.invert_gaze_y);
  z.finish();
  ObjectReader a = r.child("asap");
  a.read("enabled", c.asap.enabled);
  a.read_checked("connect", c.asap.connect, &check_target);
  a.read("retry_s", c.asap.retry_s, 0.1, 600.0);
  a.finish();
  r.finish();
}

void read_au_map(ObjectReader& vmc, std::map<std::string, std::vector<BlendTarget>>& map) {
  const nlohmann::json* v = vmc.get("au_map");
  if (!v) return;
  const std::string path = vmc.path_of("au_map");
  if (!v->is_object()) fail(path, *v, "must be an object: AU name -> [{\"shape\": name, \"gain\": g}, ...]");
  const auto& names = au_names();
  for (auto it = v->begin(); it != v->end(); ++it) {
    const std::string au_path = path + "." + it.key();
    if (std::find(names.begin(), names.end(), it.key()) == names.end()) {
      const std::string best = closest_match(it.key(), names);
      std::string list;
      for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
      throw ConfigError(au_path + ": unknown AU" + (best.empty() ? "" : "; did you mean \"" + best + "\"?") +
                        " (allowed: " + list + ")");
    }
    const auto& arr = it.value();
    if (!arr.is_array()) fail(au_path, arr, "must be an array of {\"shape\": name, \"gain\": g}");
    if (arr.size() > 16) fail(au_path, arr, "must have at most 16 targets");
    std::vector<BlendTarget> targets;
    for (std::size_t i = 0; i < arr.size(); ++i) {
      const std::string ep = au_path + "[" + std::to_string(i) + "]";
      ObjectReader t(arr[i], ep);
      BlendTarget bt;
      bt.shape.clear();
      if (!t.has("shape")) throw ConfigError(ep + ".shape: missing (each target needs a shape name)");
      t.read("shape", bt.shape);
      const std::string why = check_shape(bt.shape);
      if (!why.empty()) fail(t.path_of("shape"), bt.shape, why);
      t.read("gain", bt.gain, 0.0, 100.0);
      t.finish();
      for (const auto& other : targets)
        if (lower(other.shape) == lower(bt.shape))
          fail(t.path_of("shape"), bt.shape, "listed twice for " + it.key() + " (names match case-insensitively)");
      targets.push_back(bt);
    }
    map[it.key()] = std::move(targets);
  }
}

void read_vmc(ObjectReader r, VmcConfig& c) {
  r.read("enabled", c.enabled);
  r.read_checked("target", c.target, &check_target);
  r.read("bundle", c.bundle);
  r.read("max_datagram", c.max_datagram, 256, 65507);
  read_enum_as(r, "eyes", c.eyes, kEyes);
  read_enum_as(r, "blendshape_set", c.blendshape_set, kBlendSet);
  read_au_map(r, c.au_map);
  ObjectReader b = r.child("bone_pos");
  auto bone = [&](const char* key, std::array<double, 3>& out) {
    std::vector<double> v(out.begin(), out.end());
    b.read_number_array(key, v, 3, -10.0, 10.0);
    std::copy(v.begin(), v.end(), out.begin());
  };
  bone("Head", c.bone_pos.head);
  bone("LeftEye", c.bone_pos.left_eye);
  bone("RightEye", c.bone_pos.right_eye);
  b.finish();
  r.finish();
}

void read_csv_out(ObjectReader r, CsvOutConfig& c) {
  r.read_text("dir", c.dir, kMaxPath, true);
  r.read("greta25", c.greta25);
  r.read("openface", c.openface);
  r.finish();
  for (const char* k : {"greta25", "openface"}) {
    const bool on = std::string(k) == "greta25" ? c.greta25 : c.openface;
    if (on && c.dir.empty())
      throw ConfigError(r.path_of(k) + " = true: needs " + r.path_of("dir") + " (the directory to write to; it is empty)");
  }
}

void read_outputs(ObjectReader r, OutputsConfig& c) {
  r.read("source", c.source);
  if (r.has("source") && c.source != "auto" && !valid_stream_id(c.source))
    fail(r.path_of("source"), c.source, "must be \"auto\" or a stream id of 1-32 characters A-Z a-z 0-9 _ . -");
  r.finish();
}

void read_log(ObjectReader r, LogConfig& c) {
  read_enum_as(r, "level", c.level, kLogLevel);
  read_enum_as(r, "target", c.target, kLogTarget);
  r.finish();
}

// Checks that involve several sections.
void cross_check(const DaemonConfig& c) {
  if (!c.uses_rules()) {
    const int L = c.inference.lookahead_frames();
    if (L + c.inference.hop_frames > kModelWindowFrames)
      throw ConfigError("inference.lookahead_ms = " + std::to_string(c.inference.lookahead_ms) + " (" + std::to_string(L) +
                        " frames) with inference.hop_frames = " + std::to_string(c.inference.hop_frames) +
                        ": look-ahead + hop must be at most the " + std::to_string(kModelWindowFrames) +
                        "-frame window, i.e. lookahead_ms <= " +
                        std::to_string((kModelWindowFrames - c.inference.hop_frames) * 1000 / kFps));
  }
  if (c.greta.zmq.enabled && c.http.port != 0) {
    const HostPort z = zmq_host_port(c.greta.zmq.endpoint);
    if (z.port == c.http.port && hosts_overlap(z.host, c.http.bind))
      throw ConfigError("greta.zmq.endpoint = \"" + c.greta.zmq.endpoint + "\": TCP port " + std::to_string(z.port) +
                        " is also http.port on http.bind = \"" + c.http.bind + "\"");
  }
  if (c.udp_in.enabled) {
    if (c.udp_out.enabled)
      for (std::size_t i = 0; i < c.udp_out.targets.size(); ++i)
        if (c.udp_out.targets[i] == c.udp_in.bind)
          throw ConfigError("udp_out.targets[" + std::to_string(i) + "] = \"" + c.udp_out.targets[i] +
                            "\": is udp_in.bind (frames would be sent to the audio ingest)");
    if (c.vmc.enabled && c.vmc.target == c.udp_in.bind)
      throw ConfigError("vmc.target = \"" + c.vmc.target + "\": is udp_in.bind (VMC would be sent to the audio ingest)");
  }
}

// ---- writing ---------------------------------------------------------------------------------

ojson filter_json(const FilterConfig& f) {
  ojson j;
  j["filter"] = to_string(f.filter);
  j["cutoff_hz"] = f.cutoff_hz;
  j["min_cutoff_hz"] = f.min_cutoff_hz;
  j["beta"] = f.beta;
  j["d_cutoff_hz"] = f.d_cutoff_hz;
  j["window"] = f.window;
  j["order"] = f.order;
  j["delay_frames"] = f.delay_frames;
  return j;
}

ojson to_ordered_json(const DaemonConfig& c) {
  ojson j;
  j["model"] = c.model;

  auto& inf = j["inference"];
  inf["stochastic"] = to_string(c.inference.stochastic);
  inf["seed"] = c.inference.seed;
  inf["workers"] = c.inference.workers;
  inf["torch_threads"] = c.inference.torch_threads;
  inf["batch_max"] = c.inference.batch_max;
  inf["lookahead_ms"] = c.inference.lookahead_ms;
  inf["hop_frames"] = c.inference.hop_frames;
  inf["weights"] = to_string(c.inference.weights);

  auto& sm = j["smoothing"];
  sm["mode"] = to_string(c.smoothing.mode);
  sm["head"] = filter_json(c.smoothing.head);
  sm["gaze"] = filter_json(c.smoothing.gaze);
  sm["eyebrows"] = filter_json(c.smoothing.eyebrows);
  sm["mouth"] = filter_json(c.smoothing.mouth);
  sm["face"] = filter_json(c.smoothing.face);
  auto& bl = sm["blink"];
  bl["enabled"] = c.smoothing.blink.enabled;
  bl["threshold_mode"] = to_string(c.smoothing.blink.threshold_mode);
  bl["threshold"] = c.smoothing.blink.threshold;
  bl["refractory_frames"] = c.smoothing.blink.refractory_frames;
  bl["peak"] = c.smoothing.blink.peak;
  bl["shoulder"] = c.smoothing.blink.shoulder;

  auto& src = j["source"];
  src["mode"] = to_string(c.source.mode);
  src["mic"]["enabled"] = c.source.mic.enabled;
  src["mic"]["device"] = c.source.mic.device;
  src["mic"]["sample_rate"] = c.source.mic.sample_rate;
  src["mic"]["reopen_backoff_s"] = c.source.mic.reopen_backoff_s;
  src["mic"]["reopen_backoff_max_s"] = c.source.mic.reopen_backoff_max_s;
  src["file"]["path"] = c.source.file.path;
  src["file"]["loop"] = c.source.file.loop;
  src["file"]["paced"] = c.source.file.paced;
  src["fallback_file"] = c.source.fallback_file;

  auto& http = j["http"];
  http["bind"] = c.http.bind;
  http["port"] = c.http.port;
  http["token"] = c.http.token;
  http["token_file"] = c.http.token_file;
  http["web_root"] = c.http.web_root;
  http["io_threads"] = c.http.io_threads;

  auto& ws = j["ws"];
  ws["max_clients"] = c.ws.max_clients;
  ws["max_ingest"] = c.ws.max_ingest;
  ws["max_message_bytes"] = c.ws.max_message_bytes;
  ws["max_text_bytes"] = c.ws.max_text_bytes;
  ws["ping_interval_s"] = c.ws.ping_interval_s;
  ws["dead_after_s"] = c.ws.dead_after_s;
  ws["ingest_idle_s"] = c.ws.ingest_idle_s;
  ws["no_stream_close_s"] = c.ws.no_stream_close_s;
  ws["send_queue"] = c.ws.send_queue;
  ws["ingest_buffer_s"] = c.ws.ingest_buffer_s;
  ws["allowed_origins"] = c.ws.allowed_origins;

  j["udp_out"]["enabled"] = c.udp_out.enabled;
  j["udp_out"]["targets"] = c.udp_out.targets;

  auto& ui = j["udp_in"];
  ui["enabled"] = c.udp_in.enabled;
  ui["bind"] = c.udp_in.bind;
  ui["jitter_ms"] = c.udp_in.jitter_ms;
  ui["max_gap_s"] = c.udp_in.max_gap_s;
  ui["idle_s"] = c.udp_in.idle_s;
  ui["max_streams"] = c.udp_in.max_streams;

  auto& z = j["greta"]["zmq"];
  z["enabled"] = c.greta.zmq.enabled;
  z["endpoint"] = c.greta.zmq.endpoint;
  z["header_interval_s"] = c.greta.zmq.header_interval_s;
  z["au_c"] = to_string(c.greta.zmq.au_c);
  z["invert_gaze_y"] = c.greta.zmq.invert_gaze_y;
  auto& a = j["greta"]["asap"];
  a["enabled"] = c.greta.asap.enabled;
  a["connect"] = c.greta.asap.connect;
  a["retry_s"] = c.greta.asap.retry_s;

  auto& v = j["vmc"];
  v["enabled"] = c.vmc.enabled;
  v["target"] = c.vmc.target;
  v["bundle"] = c.vmc.bundle;
  v["max_datagram"] = c.vmc.max_datagram;
  v["eyes"] = to_string(c.vmc.eyes);
  v["blendshape_set"] = to_string(c.vmc.blendshape_set);
  ojson map = ojson::object();
  for (const auto& au : au_names()) {  // AU order, every AU
    ojson list = ojson::array();
    const auto it = c.vmc.au_map.find(au);
    if (it != c.vmc.au_map.end())
      for (const auto& t : it->second) list.push_back(ojson{{"shape", t.shape}, {"gain", t.gain}});
    map[au] = std::move(list);
  }
  v["au_map"] = std::move(map);
  v["bone_pos"]["Head"] = c.vmc.bone_pos.head;
  v["bone_pos"]["LeftEye"] = c.vmc.bone_pos.left_eye;
  v["bone_pos"]["RightEye"] = c.vmc.bone_pos.right_eye;

  j["csv_out"]["dir"] = c.csv_out.dir;
  j["csv_out"]["greta25"] = c.csv_out.greta25;
  j["csv_out"]["openface"] = c.csv_out.openface;

  j["outputs"]["source"] = c.outputs.source;

  j["log"]["level"] = to_string(c.log.level);
  j["log"]["target"] = to_string(c.log.target);
  return j;
}

// Pretty JSON: objects one key per line; arrays and objects of scalars that fit stay on one line.
bool all_scalar(const ojson& j) {
  for (const auto& e : j)
    if (e.is_structured()) return false;
  return true;
}
void pretty(const ojson& j, int indent, std::string& out) {
  const std::string pad(static_cast<std::size_t>(indent) + 2, ' ');
  if (!j.is_structured()) { out += j.dump(); return; }
  if (j.empty()) { out += j.is_array() ? "[]" : "{}"; return; }
  if (all_scalar(j)) {
    std::string line = j.is_array() ? "[" : "{";
    bool first = true;
    for (auto it = j.begin(); it != j.end(); ++it) {
      line += first ? "" : ", ";
      first = false;
      if (j.is_object()) line += ojson(it.key()).dump() + ": ";
      line += it->dump();
    }
    line += j.is_array() ? "]" : "}";
    if (line.size() + static_cast<std::size_t>(indent) <= 100 && (j.is_array() || indent >= 6)) { out += line; return; }
  }
  out += j.is_array() ? "[\n" : "{\n";
  bool first = true;
  for (auto it = j.begin(); it != j.end(); ++it) {
    out += first ? "" : ",\n";
    first = false;
    out += pad;
    if (j.is_object()) out += ojson(it.key()).dump() + ": ";
    pretty(*it, indent + 2, out);
  }
  out += "\n" + std::string(static_cast<std::size_t>(indent), ' ') + (j.is_array() ? "]" : "}");
}

std::string show_host_port(const std::string& host, int port) {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

}  // namespace

// ---- public ---------------------------------------------------------------------------------------

const char* to_string(StochasticMode v) { return kStochastic[static_cast<std::size_t>(v)]; }
const char* to_string(StitchWeights v) { return kWeights[static_cast<std::size_t>(v)]; }
const char* to_string(FilterKind v) { return kFilter[static_cast<std::size_t>(v)]; }
const char* to_string(SmoothingMode v) { return kSmoothingMode[static_cast<std::size_t>(v)]; }
const char* to_string(BlinkThresholdMode v) { return kBlinkMode[static_cast<std::size_t>(v)]; }
const char* to_string(SourceMode v) { return kSourceMode[static_cast<std::size_t>(v)]; }
const char* to_string(AuCMode v) { return kAuC[static_cast<std::size_t>(v)]; }
const char* to_string(VmcEyes v) { return kEyes[static_cast<std::size_t>(v)]; }
const char* to_string(BlendshapeSet v) { return kBlendSet[static_cast<std::size_t>(v)]; }
const char* to_string(LogLevel v) { return kLogLevel[static_cast<std::size_t>(v)]; }
const char* to_string(LogTarget v) { return kLogTarget[static_cast<std::size_t>(v)]; }

const std::vector<std::string>& au_names() {
  static const std::vector<std::string> names{"AU01", "AU02", "AU04", "AU05", "AU06", "AU07", "AU09", "AU10", "AU12",
                                              "AU14", "AU15", "AU17", "AU20", "AU23", "AU25", "AU26", "AU45"};
  return names;
}

std::map<std::string, std::vector<BlendTarget>> default_vmc_au_map() {
  auto lr = [](const std::string& base, double gain) {
    return std::vector<BlendTarget>{{base + "Left", gain}, {base + "Right", gain}};
  };
  return {
      {"AU01", {{"browInnerUp", 1.0}}},
      {"AU02", lr("browOuterUp", 1.0)},
      {"AU04", lr("browDown", 1.0)},
      {"AU05", lr("eyeWide", 1.0)},
      {"AU06", lr("cheekSquint", 1.0)},
      {"AU07", lr("eyeSquint", 1.0)},
      {"AU09", lr("noseSneer", 1.0)},
      {"AU10", lr("mouthUpperUp", 1.0)},
      {"AU12", lr("mouthSmile", 1.0)},
      {"AU14", lr("mouthDimple", 1.0)},
      {"AU15", lr("mouthFrown", 1.0)},
      {"AU17", {{"mouthShrugLower", 1.0}, {"mouthShrugUpper", 0.3}}},
      {"AU20", lr("mouthStretch", 1.0)},
      {"AU23", lr("mouthPress", 0.5)},
      {"AU25", lr("mouthLowerDown", 0.3)},
      {"AU26", {{"jawOpen", 1.0}}},
      {"AU45", lr("eyeBlink", 1.67)},
  };
}

DaemonConfig parse_config(const nlohmann::json& doc, const std::string& source) {
  DaemonConfig c;
  try {
    if (!doc.is_object())
      throw ConfigError("the configuration = " + show_json(doc) + ": must be a JSON object ({...})");
    ObjectReader root(doc, "");
    root.read_text("model", c.model, kMaxPath, false);
    read_inference(root.child("inference"), c.inference);
    read_smoothing(root.child("smoothing"), c.smoothing);
    read_source(root.child("source"), c.source);
    read_http(root.child("http"), c.http);
    read_ws(root.child("ws"), c.ws);
    read_udp_out(root.child("udp_out"), c.udp_out);
    read_udp_in(root.child("udp_in"), c.udp_in);
    read_greta(root.child("greta"), c.greta);
    read_vmc(root.child("vmc"), c.vmc);
    read_csv_out(root.child("csv_out"), c.csv_out);
    read_outputs(root.child("outputs"), c.outputs);
    read_log(root.child("log"), c.log);
    root.finish();
    cross_check(c);
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  }
  return c;
}

DaemonConfig load_config(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw ConfigError(path + ": is a directory, not a configuration file");
  std::ifstream in(path, std::ios::binary);  // a FIFO (e.g. /dev/stdin) is allowed here
  if (!in) throw ConfigError(path + ": cannot be read (" + std::error_code(errno, std::generic_category()).message() + ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  if (std::all_of(text.begin(), text.end(), [](char ch) { return ch == ' ' || ch == '\t' || ch == '\n' || ch == '\r'; }))
    throw ConfigError(path + ": the file is empty; expected a JSON object (`behaved --print-default-config` prints one)");
  return parse_config(parse_json(text, path), path);
}

nlohmann::json to_json(const DaemonConfig& c) { return nlohmann::json(to_ordered_json(c)); }

nlohmann::json to_json_redacted(const DaemonConfig& c) {
  nlohmann::json j = to_json(c);
  if (!c.http.token.empty()) j["http"]["token"] = "<redacted>";
  return j;
}

std::string default_config_text() {
  std::string out;
  pretty(to_ordered_json(DaemonConfig{}), 0, out);
  return out + "\n";
}

std::string describe_binds(const DaemonConfig& c) {
  std::ostringstream o;
  const char* exposed = "  [NOT loopback: reachable from other hosts]";
  auto row = [&](const std::string& what, const std::string& text) {
    o << what << std::string(what.size() < 16 ? 16 - what.size() : 1, ' ') << text << "\n";
  };

  std::string token = "no token";
  if (!c.http.token.empty()) token = "token from http.token";
  else if (!c.http.token_file.empty()) token = "token from " + c.http.token_file;
  row("HTTP/WebSocket", "listen tcp " + show_host_port(c.http.bind, c.http.port) + (c.http.port == 0 ? " (ephemeral port)" : "") +
                            ": /v1/frames /v1/ingest /healthz /metrics" +
                            (c.http.web_root.empty() ? "" : " / (viewer from " + c.http.web_root + ")") + ", " + token +
                            (is_loopback_host(c.http.bind) ? "" : exposed));

  if (c.greta.zmq.enabled) {
    const HostPort z = zmq_host_port(c.greta.zmq.endpoint);
    row("Greta ZeroMQ", "bind PUB " + c.greta.zmq.endpoint + " (unauthenticated)" + (is_loopback_host(z.host) ? "" : exposed));
  } else {
    row("Greta ZeroMQ", "off");
  }

  if (c.udp_in.enabled) {
    const HostPort u = split_host_port(c.udp_in.bind);
    row("UDP audio in", "listen udp " + c.udp_in.bind + (u.port == 0 ? " (ephemeral port)" : "") + ", up to " +
                            std::to_string(c.udp_in.max_streams) + " streams (unauthenticated)" +
                            (is_loopback_host(u.host) ? "" : exposed));
  } else {
    row("UDP audio in", "off");
  }

  if (c.udp_out.enabled) {
    std::string t;
    for (const auto& s : c.udp_out.targets) t += (t.empty() ? "" : ", ") + s;
    row("UDP frames out", "send to " + t);
  } else {
    row("UDP frames out", "off");
  }
  row("VMC out", c.vmc.enabled ? "send OSC to " + c.vmc.target + " (" + to_string(c.vmc.blendshape_set) + ")" : "off");
  row("Greta ASAP", c.greta.asap.enabled ? "connect to " + c.greta.asap.connect : "off");
  if (!c.csv_out.dir.empty() && (c.csv_out.greta25 || c.csv_out.openface)) {
    std::string kinds = c.csv_out.greta25 ? "greta25" : "";
    if (c.csv_out.openface) kinds += std::string(kinds.empty() ? "" : " + ") + "openface";
    row("CSV recording", "write " + kinds + " to " + c.csv_out.dir);
  } else {
    row("CSV recording", "off");
  }

  const std::string mic = "mic (" + (c.source.mic.device.empty() ? std::string("default input device") : c.source.mic.device) + ")";
  const std::string file = "file " + c.source.file.path + (c.source.file.loop ? " (looped)" : "");
  std::string src;
  switch (c.source.mode) {
    case SourceMode::automatic:
      if (!c.source.file.path.empty()) src = "auto: " + file;
      else {
        src = "auto: ";
        if (c.source.mic.enabled) src += mic + " if present, else ";
        src += c.source.fallback_file.empty() ? "none" : c.source.fallback_file + " (looped)";
      }
      break;
    case SourceMode::mic: src = mic; break;
    case SourceMode::file: src = file; break;
    case SourceMode::none: src = "none (network ingest only)"; break;
  }
  row("Audio source", src);
  row("Outputs follow", c.outputs.source == "auto" ? "auto (latest ingest stream, else mic)" : "stream " + c.outputs.source);
  return o.str();
}

}  // namespace behave::config
