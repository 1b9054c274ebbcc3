// The JSON configuration of the daemon `behaved` (design.md "What bad input gets", style.md
// patterns 9 and 10). The configuration is a composition: each module owns its options struct,
// its defaults and its table (core/schema.hpp) — the stream library (inference.*, smoothing.*),
// the network outputs (http.*, ws.*, udp_out.*, udp_in.*, greta.*, vmc.*) — and config/ adds only
// the daemon's own sections (model, the scheduling keys of inference, source, the token source of
// http, csv_out, outputs, log). One table per module generates the parser, to_json,
// `--print-default-config`, systemd/behaved.example.json and docs/configuration.md.
//
// Every key is optional; an absent key keeps its default. Every value is validated, nothing is
// clamped: a bad value, an unknown key or a wrong type is a ConfigError naming the source, the
// JSON path, the value and what is allowed, e.g.
//   behaved.json: ws.max_clients = 0: must be 1-1024
//   behaved.json: ws.max_client: unknown key; did you mean "max_clients"? (allowed here: ...)
// Relative paths are relative to the daemon's working directory.
//
// Thread safety: DaemonConfig is a plain value; the functions are reentrant. parse_config and
// load_config read the file system (http.token_file, source.file.path).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/behaviour_source.hpp"
#include "behave/core/conversation.hpp"
#include "behave/core/json_reader.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/schema.hpp"
#include "behave/net/greta_asap.hpp"
#include "behave/net/greta_zmq.hpp"
#include "behave/net/http_server.hpp"
#include "behave/net/udp_frames.hpp"
#include "behave/net/udp_ingest.hpp"
#include "behave/net/vmc.hpp"

namespace behave::config {

// Every configuration error: the JSON path, the value and what is allowed (json_reader.hpp).
using ConfigError = core::JsonError;

// ---- The daemon's own sections ---------------------------------------------------------------

// inference.workers, torch_threads, batch_max: how the daemon computes.
struct SchedulingConfig {
  int workers = 0;        // pipeline worker threads (features, windows, smoothing); 0 = cores / torch_threads
  int torch_threads = 1;  // LibTorch's intra-op threads, shared by the workers
  int batch_max = 16;     // windows of several streams in one inference call
  bool operator==(const SchedulingConfig&) const = default;
};

enum class SourceMode { automatic, mic, file, none };  // JSON "auto" | "mic" | "file" | "none"

struct MicConfig {
  bool enabled = true;
  std::string device;  // PortAudio input: "" = the default device, a number = index, else a name
  int sample_rate = 0;  // 0 = the device's default rate
  double reopen_backoff_s = 0.25, reopen_backoff_max_s = 0.5;  // frames again within 2 s of the device's return
  bool operator==(const MicConfig&) const = default;
};

struct FileSourceConfig {
  std::string path;
  bool loop = true;
  bool paced = true;
  bool operator==(const FileSourceConfig&) const = default;
};

struct SourceConfig {
  SourceMode mode = SourceMode::automatic;
  MicConfig mic;
  FileSourceConfig file;
  std::string fallback_file = "models/samples/libri_sense_and_sensibility.wav";
  bool operator==(const SourceConfig&) const = default;
};

// http.token, http.token_file: where the bearer token comes from (the token in effect is
// HttpServerOptions::token, which parse_config sets and no key names).
struct TokenConfig {
  std::string token;
  std::string token_file;
  bool operator==(const TokenConfig&) const = default;
};

struct CsvOutConfig {
  std::string dir;
  bool greta25 = false;
  bool openface = false;
  bool operator==(const CsvOutConfig&) const = default;
};

struct OutputsConfig {
  std::string source = "auto";  // the stream the push outputs follow: "auto" or a stream id
  bool operator==(const OutputsConfig&) const = default;
};

enum class LogLevel { trace, debug, info, warn, error };
enum class LogTarget { standard_error, journal };  // JSON "stderr" | "journal"

struct ShutdownConfig {
  // SIGTERM/SIGINT: /healthz says "draining", no new stream is accepted, open ingest streams get
  // this long to finish, then the rest end with reason shutdown; 0 = end them at once.
  double drain_s = 30;
  bool operator==(const ShutdownConfig&) const = default;
};

struct LogConfig {
  LogLevel level = LogLevel::info;
  LogTarget target = LogTarget::standard_error;
  bool operator==(const LogConfig&) const = default;
};

// ---- The whole configuration ----------------------------------------------------------------------

struct DaemonConfig {
  // model: a bundle directory (model.md §8), or "rules" for the rule-based teacher.
  std::string model = "models/default";
  core::InferenceOptions inference;       // inference.stochastic, seed
  core::WindowOptions windows;            // inference.hop_frames, lookahead_ms, weights
  SchedulingConfig scheduling;            // inference.workers, torch_threads, batch_max
  core::CausalSmoothing smoothing = core::CausalSmoothing::defaults();  // smoothing.*
  SourceConfig source;                    // source.*
  TokenConfig token;                      // http.token, http.token_file
  // http.bind, port, web_root, io_threads; ws.*. The daemon serves its viewer from "web" by default.
  net::HttpServerOptions http = [] {
    net::HttpServerOptions o;
    o.web_root = "web";
    return o;
  }();
  net::UdpFrameSinkConfig udp_out;        // udp_out.*
  net::UdpIngestConfig udp_in;            // udp_in.*
  net::GretaZmqConfig greta_zmq;          // greta.zmq.*
  net::GretaAsapConfig greta_asap;        // greta.asap.*
  net::VmcConfig vmc;                     // vmc.*
  CsvOutConfig csv_out;                   // csv_out.*
  OutputsConfig outputs;                  // outputs.*
  ShutdownConfig shutdown;                // shutdown.*
  core::ConversationConfig conversation;  // conversation.*
  LogConfig log;                          // log.*

  bool uses_rules() const { return model == "rules"; }
  bool operator==(const DaemonConfig&) const = default;
};

// The table of the whole configuration: the modules' tables mounted, the daemon's own keys and
// the rules between sections.
const core::schema::Schema<DaemonConfig>& daemon_schema();

// Reads, parses and validates a configuration file. Errors start with `path`; malformed JSON
// gives path:line:column; an empty file is an error.
DaemonConfig load_config(const std::string& path);
// Validates a parsed document; errors start with `source` (e.g. the file name).
DaemonConfig parse_config(const nlohmann::json& doc, const std::string& source);

// Every key, at its value. parse_config(to_json(c)) == c, and to_json(parse_config(x)) is x
// with every absent key filled in with its default. Contains http.token in clear.
nlohmann::json to_json(const DaemonConfig& c);
// The same with http.token replaced by "<redacted>" when set: for logging the effective config.
nlohmann::json to_json_redacted(const DaemonConfig& c);
// Pretty JSON (2-space indent, keys in schema order) with every key at its default: the output
// of `behaved --print-default-config` and the content of systemd/behaved.example.json.
std::string default_config_text();
// The reference of every key (docs/configuration.md): per section, each key's path, type,
// default, what is allowed and what it does, from the tables.
std::string configuration_reference();
// One line per interface: what listens where, what is sent where, and what is off, flagging
// non-loopback listeners; for the start-up log.
std::string describe_binds(const DaemonConfig& c);

// JSON names of the enums.
const char* to_string(SourceMode v);
const char* to_string(LogLevel v);
const char* to_string(LogTarget v);

}  // namespace behave::config
