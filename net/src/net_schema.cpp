#include "behave/net/net_schema.hpp"

#include <algorithm>
#include <cctype>

#include "behave/net/addresses.hpp"

namespace behave::net {

using namespace core::schema;
using core::JsonError;
using core::ObjectReader;

namespace {
constexpr std::size_t kMaxPath = 4096;
std::string check_ip_or_bracket(const std::string& s) { return check_ip(s); }
std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
std::string check_shape(const std::string& s) {
  if (s.empty() || s.size() > 64) return "a blend shape name must be 1-64 bytes";
  for (char c : s)
    if (c <= 0x20 || c >= 0x7f) return "a blend shape name must be printable ASCII without spaces";
  return "";
}
}  // namespace

bool valid_stream_id(const std::string& s) {
  if (s.empty() || s.size() > 32) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-';
  });
}

const Schema<HttpServerOptions>& http_server_schema() {
  static const Schema<HttpServerOptions> s = [] {
    using O = HttpServerOptions;
    Schema<O> t;
    t.add(text<O>({"http", "bind"}, &O::bind, 64, true,
                  "listen address of HTTP and WebSocket: an IPv4 or IPv6 literal (no brackets); 127.0.0.1 = loopback only",
                  &check_ip_or_bracket, "an IP address"));
    t.add(integer<O>({"http", "port"}, &O::port, 0, 65535, "TCP port; 0 = an ephemeral port chosen by the system (logged; for tests)"));
    t.add(text<O>({"http", "web_root"}, &O::web_root, kMaxPath, true, "directory of the live viewer served at GET /; \"\" = no viewer"));
    t.add(integer<O>({"http", "io_threads"}, &O::io_threads, 1, 64, "threads running the I/O context that serves every socket"));
    t.add(integer<O>({"ws", "max_clients"}, &O::max_clients, 1, 1024, "WebSocket connections (subscribers and ingest)"));
    t.add(integer<O>({"ws", "max_ingest"}, &O::max_ingest, 0, 1024,
                     "open WebSocket ingest streams; 0 = no ingest (/v1/ingest refused with 403)"));
    t.add(integer<O>({"ws", "max_message_bytes"}, &O::max_message_bytes, 1024, 16 * 1024 * 1024, "largest client binary message, bytes"));
    t.add(integer<O>({"ws", "max_text_bytes"}, &O::max_text_bytes, 256, 1024 * 1024, "largest client text message, bytes"));
    t.add(number<O>({"ws", "ping_interval_s"}, &O::ping_interval_s, 0.05, 3600.0, "seconds between pings to each client"));
    t.add(number<O>({"ws", "dead_after_s"}, &O::dead_after_s, 0.1, 7200.0, "a peer silent this long is dropped, s (above ping_interval_s)"));
    t.add(number<O>({"ws", "ingest_idle_s"}, &O::ingest_idle_s, 0.1, 3600.0, "an ingest stream without audio this long ends (idle), s"));
    t.add(number<O>({"ws", "no_stream_close_s"}, &O::no_stream_close_s, 0.1, 3600.0, "an ingest socket without a stream this long is closed, s"));
    t.add(integer<O>({"ws", "send_queue"}, &O::send_queue, 1, 10000, "frames queued per client; when full, the oldest is dropped"));
    t.add(number<O>({"ws", "ingest_buffer_s"}, &O::ingest_buffer_s, 0.5, 300.0,
                    "audio an ingest stream may have unprocessed before reading pauses (TCP backpressure), s"));
    t.add(strings<O>({"ws", "allowed_origins"}, &O::allowed_origins, 64, &check_origin,
                     "Origins \"http[s]://host[:port]\", at most 64",
                     "browser Origins accepted besides localhost, 127.0.0.1 and [::1] (any port)"));
    t.rule([](const O& o, const Paths& p) {
      if (o.max_ingest > o.max_clients)
        throw JsonError(p({"ws", "max_ingest"}) + " = " + std::to_string(o.max_ingest) + ": must not exceed " +
                        p({"ws", "max_clients"}) + " = " + std::to_string(o.max_clients) +
                        " (each ingest stream is a WebSocket connection)");
      if (!(o.dead_after_s > o.ping_interval_s))
        throw JsonError(p({"ws", "dead_after_s"}) + " = " + show_number(o.dead_after_s) + ": must be above " +
                        p({"ws", "ping_interval_s"}) + " = " + show_number(o.ping_interval_s));
    });
    return t;
  }();
  return s;
}

const Schema<UdpFrameSinkConfig>& udp_out_schema() {
  static const Schema<UdpFrameSinkConfig> s = [] {
    using O = UdpFrameSinkConfig;
    Schema<O> t;
    t.add(boolean<O>({"udp_out", "enabled"}, &O::enabled, "JSON frame datagrams to the targets (protocols.md §3.1)"));
    t.add(strings<O>({"udp_out", "targets"}, &O::targets, 16, &check_target, "\"host:port\", 1-16 when enabled",
                     "destinations of the frame datagrams"));
    t.rule([](const O& o, const Paths& p) {
      if (o.enabled && o.targets.empty())
        throw JsonError(p({"udp_out", "targets"}) + " = []: " + p({"udp_out", "enabled"}) + " = true needs at least one target");
    });
    return t;
  }();
  return s;
}

const Schema<UdpIngestConfig>& udp_in_schema() {
  static const Schema<UdpIngestConfig> s = [] {
    using O = UdpIngestConfig;
    Schema<O> t;
    t.add(boolean<O>({"udp_in", "enabled"}, &O::enabled, "binary audio ingest: the 32-byte BHVA header + PCM (protocols.md §3.2)"));
    t.add(text<O>({"udp_in", "bind"}, &O::bind, 64, true, "listen address \"IP:port\"; port 0 = ephemeral", &check_ip_port,
                  "\"IP:port\""));
    t.add(integer<O>({"udp_in", "jitter_ms"}, &O::jitter_ms, 0, 1000, "reorder buffer, ms"));
    t.add(number<O>({"udp_in", "max_gap_s"}, &O::max_gap_s, 0.05, 60.0, "a larger jump in the sample clock ends the stream (gap), s"));
    t.add(number<O>({"udp_in", "idle_s"}, &O::idle_s, 0.1, 3600.0, "silence that ends a stream (idle), s"));
    t.add(integer<O>({"udp_in", "max_streams"}, &O::max_streams, 1, 256, "concurrent UDP streams; the receive buffer is sized for them (20 ms datagrams, jitter_ms or at least 100 ms)"));
    t.rule([](const O& o, const Paths& p) {
      const double jitter_s = o.jitter_ms / 1000.0;
      const std::string j = p({"udp_in", "jitter_ms"}) + " = " + std::to_string(o.jitter_ms);
      if (!(o.max_gap_s > jitter_s))
        throw JsonError(p({"udp_in", "max_gap_s"}) + " = " + show_number(o.max_gap_s) + ": must be longer than " + j + " ms");
      if (!(o.idle_s > jitter_s))
        throw JsonError(p({"udp_in", "idle_s"}) + " = " + show_number(o.idle_s) + ": must be longer than " + j + " ms");
    });
    return t;
  }();
  return s;
}

const Schema<GretaZmqConfig>& greta_zmq_schema() {
  static const Schema<GretaZmqConfig> s = [] {
    using O = GretaZmqConfig;
    Schema<O> t;
    t.add(boolean<O>({"greta", "zmq", "enabled"}, &O::enabled, "the ZeroMQ PUB for Greta's \"OpenFace2 Output Stream Reader\""));
    t.add(text<O>({"greta", "zmq", "endpoint"}, &O::endpoint, 256, true,
                  "where the PUB binds: tcp://IP:port, tcp://*:port (all interfaces) or tcp://IP:* (an ephemeral port); no host names",
                  &check_zmq_tcp_endpoint, "tcp://IP:port"));
    t.add(number<O>({"greta", "zmq", "header_interval_s"}, &O::header_interval_s, 0.1, 60.0, "the HEADER message is repeated this often, s"));
    t.add(choice<O>({"greta", "zmq", "au_c"}, &O::au_c, {"ones", "threshold"}, "AU*_c: all 1, or 1 iff AU_r >= 1.0"));
    t.add(boolean<O>({"greta", "zmq", "invert_gaze_y"}, &O::invert_gaze_y, "negate gaze_*_y and gaze_angle_y (protocols.md §4.1 note 6)"));
    return t;
  }();
  return s;
}

const Schema<GretaAsapConfig>& greta_asap_schema() {
  static const Schema<GretaAsapConfig> s = [] {
    using O = GretaAsapConfig;
    Schema<O> t;
    t.add(boolean<O>({"greta", "asap", "enabled"}, &O::enabled, "ASAP / MODIFF lines to Greta's TCP server (protocols.md §4.3)"));
    t.add(text<O>({"greta", "asap", "connect"}, &O::connect, 256, true, "Greta's server, host:port (ASAP 4000, MODIFF 5561)",
                  &check_target, "host:port"));
    t.add(number<O>({"greta", "asap", "retry_s"}, &O::retry_s, 0.1, 600.0, "reconnect delay after a refused or lost connection, s"));
    return t;
  }();
  return s;
}

const Schema<VmcConfig>& vmc_schema() {
  static const Schema<VmcConfig> s = [] {
    using O = VmcConfig;
    Schema<O> t;
    t.add(boolean<O>({"vmc", "enabled"}, &O::enabled, "OSC over UDP to a VMC Marionette (protocols.md §6)"));
    t.add(text<O>({"vmc", "target"}, &O::target, 256, true, "the Marionette, host:port", &check_target, "host:port"));
    t.add(boolean<O>({"vmc", "bundle"}, &O::bundle, "one OSC bundle per frame (split at max_datagram), or bare messages"));
    t.add(integer<O>({"vmc", "max_datagram"}, &O::max_datagram, 256, 65507, "largest datagram, bytes; larger bundles are split"));
    t.add(choice<O>({"vmc", "eyes"}, &O::eyes, {"bones", "blendshapes", "both"}, "eye bones, eyeLook* blend shapes, or both"));
    t.add(choice<O>({"vmc", "blendshape_set"}, &O::blendshape_set, {"arkit", "vrm0"},
                    "arkit: the 52 ARKit shapes through au_map; vrm0: the VRM 0.x presets (Blink, A, Joy, Angry, Sorrow)"));
    t.add(custom<O>(
        {"vmc", "au_map"}, "object", "AU -> [{\"shape\", \"gain\"}], at most 16 per AU",
        "with blendshape_set arkit: AU name -> [{\"shape\": name, \"gain\": g}, ...]; w = clamp(gain·AU_r/5, 0, 1). AUs "
        "given replace their list ([] maps an AU to nothing); the others keep the protocols.md §6 table",
        [](ObjectReader& r, const std::string& key, O& o, const std::string& path) {
          const nlohmann::json* v = r.get(key);
          if (!v) return;
          if (!v->is_object())
            throw JsonError(path + " = " + core::show_json(*v) + ": must be an object: AU name -> [{\"shape\": name, \"gain\": g}, ...]");
          const auto& names = vmc_au_names();
          std::vector<VmcAuTarget> out = o.au_map;
          for (auto it = v->begin(); it != v->end(); ++it) {
            const std::string au_path = path + "." + it.key();
            if (std::find(names.begin(), names.end(), it.key()) == names.end()) {
              const std::string best = core::closest_match(it.key(), names);
              std::string list;
              for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
              throw JsonError(au_path + ": unknown AU" + (best.empty() ? "" : "; did you mean \"" + best + "\"?") + " (allowed: " + list + ")");
            }
            const auto& arr = it.value();
            if (!arr.is_array()) throw JsonError(au_path + " = " + core::show_json(arr) + ": must be an array of {\"shape\": name, \"gain\": g}");
            if (arr.size() > 16) throw JsonError(au_path + " = " + core::show_json(arr) + ": must have at most 16 targets");
            std::vector<VmcAuTarget> targets;
            for (std::size_t i = 0; i < arr.size(); ++i) {
              const std::string ep = au_path + "[" + std::to_string(i) + "]";
              ObjectReader tr(arr[i], ep);
              VmcAuTarget bt{it.key(), "", 1.0};
              if (!tr.has("shape")) throw JsonError(ep + ".shape: missing (each target needs a shape name)");
              tr.read("shape", bt.shape);
              if (const std::string why = check_shape(bt.shape); !why.empty())
                throw JsonError(tr.path_of("shape") + " = " + core::show_json(bt.shape) + ": " + why);
              tr.read("gain", bt.gain, 0.0, 100.0);
              tr.finish();
              for (const auto& other : targets)
                if (lower(other.shape) == lower(bt.shape))
                  throw JsonError(tr.path_of("shape") + " = " + core::show_json(bt.shape) + ": listed twice for " + it.key() +
                                  " (names match case-insensitively)");
              targets.push_back(bt);
            }
            std::erase_if(out, [&](const VmcAuTarget& e) { return e.au == it.key(); });
            out.insert(out.end(), targets.begin(), targets.end());
          }
          // AU by AU, in channel order (stable within an AU).
          std::stable_sort(out.begin(), out.end(), [&](const VmcAuTarget& a, const VmcAuTarget& b) {
            return std::find(names.begin(), names.end(), a.au) < std::find(names.begin(), names.end(), b.au);
          });
          o.au_map = std::move(out);
        },
        [](const O& o, const std::string& path) {
          const auto& names = vmc_au_names();
          for (std::size_t i = 0; i < o.au_map.size(); ++i) {
            const auto& e = o.au_map[i];
            const std::string key = path + "[" + std::to_string(i) + "]";
            if (std::find(names.begin(), names.end(), e.au) == names.end())
              throw JsonError(key + ".au = \"" + e.au + "\": not one of the 17 output AUs (AU01 … AU45)");
            if (const std::string why = check_shape(e.shape); !why.empty()) throw JsonError(key + ".shape = \"" + e.shape + "\": " + why);
            if (!std::isfinite(e.gain) || e.gain < 0 || e.gain > 100)
              throw JsonError(key + ".gain = " + show_number(e.gain) + ": must be 0 to 100");
          }
        },
        [](const O& o) {
          ojson map = ojson::object();
          for (const auto& au : vmc_au_names()) {  // AU order, every AU
            ojson list = ojson::array();
            for (const auto& e : o.au_map)
              if (e.au == au) list.push_back(ojson{{"shape", e.shape}, {"gain", number_json(e.gain)}});
            map[au] = std::move(list);
          }
          return map;
        }));
    const std::pair<const char*, std::array<double, 3> O::*> bones[] = {
        {"Head", &O::head_pos}, {"LeftEye", &O::left_eye_pos}, {"RightEye", &O::right_eye_pos}};
    for (const auto& [name, member] : bones) {
      const auto m = member;
      t.add(custom<O>(
          {"vmc", "bone_pos", name}, "array", "3 numbers, -10 to 10", std::string("rest local position [x, y, z] of the ") + name + " bone, m",
          [m](ObjectReader& r, const std::string& key, O& o, const std::string&) {
            std::vector<double> v((o.*m).begin(), (o.*m).end());
            r.read_number_array(key, v, 3, -10.0, 10.0);
            std::copy(v.begin(), v.end(), (o.*m).begin());
          },
          [m](const O& o, const std::string& path) {
            for (std::size_t i = 0; i < 3; ++i)
              if (!std::isfinite((o.*m)[i]) || std::abs((o.*m)[i]) > 10)
                throw JsonError(path + "[" + std::to_string(i) + "] = " + show_number((o.*m)[i]) + ": must be -10 to 10");
          },
          [m](const O& o) {
            ojson a = ojson::array();
            for (double x : o.*m) a.push_back(number_json(x));
            return a;
          }));
    }
    return t;
  }();
  return s;
}

}  // namespace behave::net
