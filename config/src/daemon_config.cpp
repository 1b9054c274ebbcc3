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

#include "behave/core/stream_schema.hpp"
#include "behave/net/addresses.hpp"
#include "behave/net/net_schema.hpp"

namespace behave::config {

using namespace core::schema;
using core::JsonError;
using core::ObjectReader;
using net::check_host;
using net::check_host_port;
using net::HostPort;
using net::is_loopback_host;
using net::split_host_port;

namespace {

constexpr std::size_t kMaxPath = 4096;
const std::vector<std::string> kSourceMode{"auto", "mic", "file", "none"};
const std::vector<std::string> kLogLevel{"trace", "debug", "info", "warn", "error"};
const std::vector<std::string> kLogTarget{"stderr", "journal"};

[[noreturn]] void fail(const std::string& path, const nlohmann::json& value, const std::string& why) {
  throw ConfigError(path + " = " + core::show_json(value) + ": " + why);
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

std::string check_readable_file_or_empty(const std::string& p) { return p.empty() ? "" : check_readable_file(p); }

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

// The host and port of a ZeroMQ tcp:// endpoint; port 0 for an ephemeral one (host:*).
HostPort zmq_host_port(const std::string& endpoint) {
  const std::string rest = endpoint.substr(6);  // after tcp://
  if (rest.rfind("*:", 0) == 0) return HostPort{"*", std::stoi(rest.substr(2))};
  if (rest.size() > 2 && rest.compare(rest.size() - 2, 2, ":*") == 0) return HostPort{split_host_port(rest.substr(0, rest.size() - 2) + ":1").host, 0};
  return split_host_port(rest);
}

// ---- The daemon's own tables ---------------------------------------------------------------------

Schema<SchedulingConfig> scheduling_schema() {
  using S = SchedulingConfig;
  Schema<S> t;
  t.add(integer<S>({"workers"}, &S::workers, 0, 64,
                   "pipeline worker threads: features, windows, inference and smoothing, each on its share of the streams; 0 = "
                   "the cores / torch_threads (at least 1)"));
  t.add(integer<S>({"torch_threads"}, &S::torch_threads, 1, 256,
                   "LibTorch intra-op threads, one pool shared by the workers; workers x torch_threads above the cores "
                   "oversubscribes them (logged as a warning)"));
  t.add(integer<S>({"batch_max"}, &S::batch_max, 1, 1024, "most windows (of any streams) in one inference call"));
  return t;
}

Schema<SourceConfig> source_schema() {
  using S = SourceConfig;
  Schema<S> t;
  t.add(choice<S>({"mode"}, &S::mode, kSourceMode,
                  "the daemon's local audio: auto (source.file.path if set, else the microphone if enabled and present, else "
                  "fallback_file looped), mic, file, or none (network ingest only, which is always available)"));
  t.add(boolean<S>({"mic", "enabled"}, [](S& s) -> bool& { return s.mic.enabled; }, "the microphone may be used (auto or mic)"));
  t.add(text<S>({"mic", "device"}, [](S& s) -> std::string& { return s.mic.device; }, 256, true,
                "PortAudio input device, by name or index (\"3\"); \"\" = the system's default input"));
  t.add(custom<S>(
      {"mic", "sample_rate"}, "integer", "0, or 8000-192000", "capture rate, Hz; 0 = the device's default rate",
      [](ObjectReader& r, const std::string& key, S& s, const std::string& path) {
        r.read(key, s.mic.sample_rate, 0, 192000);
        if (s.mic.sample_rate != 0 && s.mic.sample_rate < 8000) fail(path, s.mic.sample_rate, "must be 0 (the device's default) or 8000-192000");
      },
      [](const S& s, const std::string& path) {
        if (s.mic.sample_rate != 0 && (s.mic.sample_rate < 8000 || s.mic.sample_rate > 192000))
          fail(path, s.mic.sample_rate, "must be 0 (the device's default) or 8000-192000");
      },
      [](const S& s) { return ojson(s.mic.sample_rate); }));
  t.add(number<S>({"mic", "reopen_backoff_s"}, [](S& s) -> double& { return s.mic.reopen_backoff_s; }, 0.1, 3600.0,
                  "wait before reopening a lost device, doubled after each failed attempt, s"));
  t.add(number<S>({"mic", "reopen_backoff_max_s"}, [](S& s) -> double& { return s.mic.reopen_backoff_max_s; }, 0.1, 3600.0,
                  "the longest such wait, s (at least reopen_backoff_s)"));
  t.add(text<S>({"file", "path"}, [](S& s) -> std::string& { return s.file.path; }, kMaxPath, true,
                "an audio file (anything libsndfile reads) played as the local stream in place of the microphone; \"\" = none; "
                "checked when the configuration is read",
                &check_readable_file_or_empty));
  t.add(boolean<S>({"file", "loop"}, [](S& s) -> bool& { return s.file.loop; }, "restart at the end, or end the stream (reason stop)"));
  t.add(boolean<S>({"file", "paced"}, [](S& s) -> bool& { return s.file.paced; },
                   "real-time pacing like a microphone, or as fast as the pipeline takes it (then loop must be false)"));
  t.add(text<S>({"fallback_file"}, &S::fallback_file, kMaxPath, true,
                "what mode auto plays, looped, when there is no microphone; \"\" = nothing; checked when it is used"));
  t.rule([](const S& s, const Paths& p) {
    if (s.mic.reopen_backoff_max_s < s.mic.reopen_backoff_s)
      fail(p({"mic", "reopen_backoff_max_s"}), number_json(s.mic.reopen_backoff_max_s),
           "must be at least " + p({"mic", "reopen_backoff_s"}) + " = " + show_number(s.mic.reopen_backoff_s));
    if (s.file.loop && !s.file.paced)
      throw ConfigError(p({"file", "paced"}) + " = false with " + p({"file", "loop"}) +
                        " = true: an unpaced file would loop forever at full speed; set loop to false or paced to true");
    if (s.mode == SourceMode::mic && !s.mic.enabled)
      throw ConfigError(p("mode") + " = \"mic\": needs " + p({"mic", "enabled"}) + " = true");
    if (s.mode == SourceMode::file && s.file.path.empty())
      throw ConfigError(p("mode") + " = \"file\": needs " + p({"file", "path"}) + " (it is empty)");
  });
  return t;
}

Schema<TokenConfig> token_schema() {
  using T = TokenConfig;
  Schema<T> t;
  Field<T> token = custom<T>(
      {"token"}, "string", "1-1024 token characters (A-Z a-z 0-9 - . _ ~ + /, then =), or """,
      "bearer token required on /v1/* and /metrics (Authorization: Bearer); \"\" = none; never shown in errors or logs",
      [](ObjectReader& r, const std::string& key, T& c, const std::string& path) {
        const nlohmann::json* v = r.get(key);
        if (!v) return;
        if (!v->is_string()) throw ConfigError(path + " (value not shown): must be a string");
        c.token = v->get<std::string>();
        if (!c.token.empty() && !valid_token(c.token))
          throw ConfigError(path + " (value not shown): " + kTokenRule + ", or "" for no token");
      },
      [](const T& c, const std::string& path) {
        if (!c.token.empty() && !valid_token(c.token)) throw ConfigError(path + " (value not shown): " + kTokenRule + ", or "" for no token");
      },
      [](const T& c) { return ojson(c.token); });
  token.secret = true;
  t.add(std::move(token));
  t.add(text<T>({"token_file"}, &T::token_file, kMaxPath, true,
                "a file holding the token (trailing whitespace ignored), read when the configuration is read; not with token"));
  t.rule([](const T& c, const Paths& p) {
    if (!c.token.empty() && !c.token_file.empty())
      throw ConfigError(p("token") + " and " + p("token_file") + " are both set: use one of them");
  });
  return t;
}

Schema<CsvOutConfig> csv_out_schema() {
  using C = CsvOutConfig;
  Schema<C> t;
  t.add(text<C>({"dir"}, &C::dir, kMaxPath, true, "directory of the recordings <stream>-<epoch>.*.csv; \"\" = none"));
  t.add(boolean<C>({"greta25"}, &C::greta25, "Greta's 25 fps 32-column CSV (protocols.md §4.2), written row by row"));
  t.add(boolean<C>({"openface"}, &C::openface, "the OpenFace 2.x 53-column CSV at 30 fps (protocols.md §5)"));
  t.rule([](const C& c, const Paths& p) {
    for (const char* k : {"greta25", "openface"}) {
      const bool on = std::string(k) == "greta25" ? c.greta25 : c.openface;
      if (on && c.dir.empty()) throw ConfigError(p(k) + " = true: needs " + p("dir") + " (the directory to write to; it is empty)");
    }
  });
  return t;
}

std::string check_output_source(const std::string& s) {
  return s == "auto" || net::valid_stream_id(s) ? "" : "must be \"auto\" or a stream id of 1-32 characters A-Z a-z 0-9 _ . -";
}

std::string check_partner_id(const std::string& s) {
  return s.empty() || net::valid_stream_id(s) ? "" : "must be \"\" (none) or a stream id of 1-32 characters A-Z a-z 0-9 _ . -";
}
std::string check_stream_id(const std::string& s) {
  return net::valid_stream_id(s) ? "" : "must be a stream id of 1-32 characters A-Z a-z 0-9 _ . -";
}

Schema<core::ConversationConfig> conversation_schema() {
  using C = core::ConversationConfig;
  Schema<C> t;
  t.add(boolean<C>({"enabled"}, &C::enabled,
                   "agent streams get modes (speaking, listening, idle: the listener's rules and idle behaviour when the "
                   "agent is silent) and a style; false: every frame is the model's, as before"));
  t.add(text<C>({"partner"}, &C::partner, 32, true,
                "the partner stream every agent stream listens to when its start names none (e.g. \"mic\" for the "
                "interlocutor's microphone); \"\" = none",
                &check_partner_id, "\"\" or [A-Za-z0-9_.-]{1,32}"));
  t.add(strings<C>({"partner_streams"}, &C::partner_streams, 64, &check_stream_id, "stream ids, at most 64",
                   "streams that are partners whatever their source (mic, file, UDP, WebSocket): their speech is listened "
                   "to, their faces are not published"));
  for (const auto& f : core::style_fields()) {
    t.add(number<C>({"style", f.name}, [m = f.member](C& c) -> double& { return c.style.*m; }, f.lo, f.hi,
                    std::string("the default style of agent streams: ") + f.help));
  }
  return t;
}

}  // namespace

// ---- The whole table ----------------------------------------------------------------------------

const Schema<DaemonConfig>& daemon_schema() {
  static const Schema<DaemonConfig> s = [] {
    using D = DaemonConfig;
    Schema<D> t;
    t.add(text<D>({"model"}, &D::model, kMaxPath, false,
                  "a model bundle directory (model.md §8), or \"rules\" for the rule-based teacher (a bundle directory named "
                  "rules is ./rules); the bundle is checked when it is loaded"));
    t.mount({"inference"}, core::inference_schema(), [](D& d) -> core::InferenceOptions& { return d.inference; });
    t.mount({"inference"}, scheduling_schema(), [](D& d) -> SchedulingConfig& { return d.scheduling; });
    t.mount({"inference"}, core::window_schema(), [](D& d) -> core::WindowOptions& { return d.windows; });
    t.mount({"smoothing"}, core::smoothing_schema(), [](D& d) -> core::CausalSmoothing& { return d.smoothing; });
    t.mount({"source"}, source_schema(), [](D& d) -> SourceConfig& { return d.source; });
    t.mount({}, net::http_server_schema(), [](D& d) -> net::HttpServerOptions& { return d.http; });
    t.mount({"http"}, token_schema(), [](D& d) -> TokenConfig& { return d.token; });
    t.mount({}, net::udp_out_schema(), [](D& d) -> net::UdpFrameSinkConfig& { return d.udp_out; });
    t.mount({}, net::udp_in_schema(), [](D& d) -> net::UdpIngestConfig& { return d.udp_in; });
    t.mount({}, net::greta_zmq_schema(), [](D& d) -> net::GretaZmqConfig& { return d.greta_zmq; });
    t.mount({}, net::greta_asap_schema(), [](D& d) -> net::GretaAsapConfig& { return d.greta_asap; });
    t.mount({}, net::vmc_schema(), [](D& d) -> net::VmcConfig& { return d.vmc; });
    t.mount({"csv_out"}, csv_out_schema(), [](D& d) -> CsvOutConfig& { return d.csv_out; });
    t.add(text<D>({"outputs", "source"}, [](D& d) -> std::string& { return d.outputs.source; }, 256, true,
                  "the stream the push outputs (UDP frames, Greta, VMC) follow: \"auto\" (the most recently started active "
                  "ingest stream, else mic) or a stream id",
                  &check_output_source, "\"auto\" or [A-Za-z0-9_.-]{1,32}"));
    t.add(number<D>({"shutdown", "drain_s"}, [](D& d) -> double& { return d.shutdown.drain_s; }, 0.0, 3600.0,
                    "on SIGTERM or SIGINT: how long open ingest streams get to finish (no new stream is accepted, /healthz "
                    "answers 503 \"draining\"), after which the rest end with reason shutdown; a second signal ends them at "
                    "once, s"));
    t.mount({"conversation"}, conversation_schema(), [](D& d) -> core::ConversationConfig& { return d.conversation; });
    t.add(choice<D>({"log", "level"}, [](D& d) -> LogLevel& { return d.log.level; }, kLogLevel,
                    "the least severe message logged; SIGHUP applies a new level at once"));
    t.add(choice<D>({"log", "target"}, [](D& d) -> LogTarget& { return d.log.target; }, kLogTarget,
                    "standard error, or the systemd journal"));
    // Checks that involve several sections.
    t.rule([](const D& c, const Paths&) {
      if (!c.uses_rules()) {
        const int L = c.windows.lookahead_frames, H = c.windows.hop_frames;
        if (L + H > core::kWindowFrames)
          throw ConfigError("inference.lookahead_ms = " + std::to_string(core::lookahead_ms_of_frames(L)) + " (" + std::to_string(L) +
                            " frames) with inference.hop_frames = " + std::to_string(H) + ": look-ahead + hop must be at most the " +
                            std::to_string(core::kWindowFrames) + "-frame window, i.e. lookahead_ms <= " +
                            std::to_string((core::kWindowFrames - H) * 1000 / core::kFps));
      }
      if (c.greta_zmq.enabled && c.http.port != 0) {
        const HostPort z = zmq_host_port(c.greta_zmq.endpoint);
        if (z.port != 0 && z.port == c.http.port && hosts_overlap(z.host, c.http.bind))
          throw ConfigError("greta.zmq.endpoint = \"" + c.greta_zmq.endpoint + "\": TCP port " + std::to_string(z.port) +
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
    });
    return t;
  }();
  return s;
}

// ---- Writing -------------------------------------------------------------------------------------

namespace {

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

const char* to_string(SourceMode v) { return kSourceMode[static_cast<std::size_t>(v)].c_str(); }
const char* to_string(LogLevel v) { return kLogLevel[static_cast<std::size_t>(v)].c_str(); }
const char* to_string(LogTarget v) { return kLogTarget[static_cast<std::size_t>(v)].c_str(); }

DaemonConfig parse_config(const nlohmann::json& doc, const std::string& source) {
  DaemonConfig c;
  try {
    if (!doc.is_object())
      throw ConfigError("the configuration = " + core::show_json(doc) + ": must be a JSON object ({...})");
    daemon_schema().parse(doc, c);
    // The token in effect: http.token, or http.token_file's contents.
    c.http.token = c.token.token.empty() && !c.token.token_file.empty() ? read_token_file("http.token_file", c.token.token_file)
                                                                        : c.token.token;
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
  return parse_config(core::parse_json(text, path), path);
}

nlohmann::json to_json(const DaemonConfig& c) { return nlohmann::json(daemon_schema().write(c)); }

nlohmann::json to_json_redacted(const DaemonConfig& c) {
  nlohmann::json j = to_json(c);
  for (const auto& f : daemon_schema().fields())
    if (f.secret) {
      nlohmann::json* at = &j;
      for (const auto& k : f.path) at = &(*at)[k];
      if (at->is_string() && !at->get<std::string>().empty()) *at = "<redacted>";
    }
  return j;
}

std::string default_config_text() {
  std::string out;
  pretty(daemon_schema().write(DaemonConfig{}), 0, out);
  return out + "\n";
}

std::string configuration_reference() {
  std::ostringstream o;
  o << "# behaved configuration reference\n\n"
       "<!-- Generated from the option tables (config/, core/stream, net/) by `behaved --print-config-reference`;\n"
       "     do not edit: the test DaemonConfigDefaults.ReferenceDocumentIsCurrent fails when this file is stale. -->\n\n"
       "One JSON object; every key is optional and an absent key keeps its default; unknown keys, wrong types\n"
       "and values out of range are refused with their JSON path (`behaved --check-config FILE`).\n"
       "`behaved --print-default-config` prints every key at its default (`systemd/behaved.example.json`).\n"
       "Relative paths are relative to the daemon's working directory.\n";
  std::string section;
  const DaemonConfig defaults;
  for (const auto& k : describe(daemon_schema(), defaults)) {
    const std::string top = k.path.substr(0, k.path.find('.'));
    if (top != section) {
      section = top;
      o << "\n## `" << section << "`\n\n| key | type | default | allowed | what it does |\n|---|---|---|---|---|\n";
    }
    std::string def = k.default_value.dump();
    if (def.size() > 60) def = "see `behaved --print-default-config`";
    auto cell = [](std::string s) {
      std::string out;
      for (char ch : s) out += ch == '|' ? std::string("\\|") : std::string(1, ch);
      return out;
    };
    o << "| `" << k.path << "` | " << k.type << " | `" << cell(def) << "` | " << cell(k.allowed) << " | " << cell(k.doc) << " |\n";
  }
  return o.str();
}

std::string describe_binds(const DaemonConfig& c) {
  std::ostringstream o;
  const char* exposed = "  [NOT loopback: reachable from other hosts]";
  auto row = [&](const std::string& what, const std::string& text) {
    o << what << std::string(what.size() < 16 ? 16 - what.size() : 1, ' ') << text << "\n";
  };

  std::string token = "no token";
  if (!c.token.token.empty()) token = "token from http.token";
  else if (!c.token.token_file.empty()) token = "token from " + c.token.token_file;
  row("HTTP/WebSocket", "listen tcp " + show_host_port(c.http.bind, c.http.port) + (c.http.port == 0 ? " (ephemeral port)" : "") +
                            ": /v1/frames /v1/ingest /healthz /metrics" +
                            (c.http.web_root.empty() ? "" : " / (viewer from " + c.http.web_root + ")") + ", " + token +
                            (is_loopback_host(c.http.bind) ? "" : exposed));

  if (c.greta_zmq.enabled) {
    const HostPort z = zmq_host_port(c.greta_zmq.endpoint);
    row("Greta ZeroMQ", "bind PUB " + c.greta_zmq.endpoint + " (unauthenticated)" + (is_loopback_host(z.host) ? "" : exposed));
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
  row("VMC out", c.vmc.enabled ? "send OSC to " + c.vmc.target + " (" + std::string(c.vmc.blendshape_set == net::VmcBlendshapeSet::vrm0 ? "vrm0" : "arkit") + ")" : "off");
  row("Greta ASAP", c.greta_asap.enabled ? "connect to " + c.greta_asap.connect : "off");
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
