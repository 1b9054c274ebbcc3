// The JSON configuration of the daemon `behaved`: schema, defaults, validation and printing
// (design.md "What bad input gets", style.md patterns 9 and 10). Every key below is optional;
// an absent key keeps its default. Every value is validated, nothing is clamped: a bad value,
// an unknown key or a wrong type is a ConfigError naming the source, the JSON path, the value
// and what is allowed, e.g.
//   behaved.json: ws.max_clients = 0: must be 1-1024
//   behaved.json: ws.max_client: unknown key; did you mean "max_clients"? (allowed here: ...)
// Key names follow protocols.md, model.md §7, §9, §10 where those documents name them.
// Relative paths are relative to the daemon's working directory.
//
// Thread safety: DaemonConfig is a plain value; the functions are reentrant. parse_config and
// load_config read the file system (http.token_file, source.file.path).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/config/addresses.hpp"  // ConfigError

namespace behave::config {

inline constexpr int kFps = 30;                // frames per second of every output (protocols.md §1.3)
inline constexpr int kModelWindowFrames = 120;  // the model window (model.md §8, §10)

// ---- inference (model.md §7 item 4, §10) ------------------------------------------------------

enum class StochasticMode { none, dropout, noise };  // JSON "none" | "dropout" | "noise"
enum class StitchWeights { uniform, hann };          // JSON "uniform" | "hann"

struct InferenceConfig {
  // inference.stochastic: "none" (default: eval mode, deterministic), "dropout" (Dropout layers
  // on), "noise" (the CGAN's z; the bundle must be a cgan_conv, checked when it is loaded).
  StochasticMode stochastic = StochasticMode::none;
  // inference.seed: RNG seed of the stochastic modes, reseeded with (seed, window index) per
  // window. Integer 0 to 9223372036854775807; default 0.
  std::uint64_t seed = 0;
  // inference.workers: pipeline worker threads (features, model, smoothing). 1-64; default 1.
  int workers = 1;
  // inference.torch_threads: LibTorch intra-op threads per worker. 1-256; default 1.
  int torch_threads = 1;
  // inference.batch_max: most streams' windows batched into one inference call. 1-1024; default 16.
  int batch_max = 16;
  // inference.lookahead_ms: model look-ahead in ms; L = ceil(lookahead_ms·30/1000) frames.
  // 0-4000, default 0 (strictly causal). With a bundle, L + hop_frames must not exceed the
  // 120-frame window (L ≤ 111 at hop 9, i.e. lookahead_ms ≤ 3700).
  int lookahead_ms = 0;
  // inference.hop_frames: frames between window starts (9 = 300 ms). 1-120; default 9.
  int hop_frames = 9;
  // inference.weights: how overlapping windows are averaged, "uniform" (default) or "hann".
  StitchWeights weights = StitchWeights::uniform;

  int lookahead_frames() const { return (lookahead_ms * kFps + 999) / 1000; }  // L
  bool operator==(const InferenceConfig&) const = default;
};

// ---- smoothing (model.md §9; mirrors core::CausalSmoothing, core::CausalFilterSpec, ----------
// ---- core::BlinkRule)                                                                ----------

enum class FilterKind { none, one_euro, butter2, sg_causal };  // JSON names as written
enum class SmoothingMode { causal, none };
enum class BlinkThresholdMode { midrange, absolute };

// smoothing.<group> with <group> = head, gaze, eyebrows, mouth, face (AU05-AU10). Parameters
// of the other filters are validated but unused.
struct FilterConfig {
  // filter: "none", "one_euro", "butter2" (2nd-order Butterworth), "sg_causal".
  FilterKind filter = FilterKind::none;
  // cutoff_hz (butter2): -3 dB frequency in Hz, above 0 and below 15 (half of 30 fps). Default 2.
  double cutoff_hz = 2.0;
  // min_cutoff_hz, beta, d_cutoff_hz (one_euro): Hz above 0 and below 15; beta 0-1000 (s/unit).
  // Defaults 1, 0, 1.
  double min_cutoff_hz = 1.0, beta = 0.0, d_cutoff_hz = 1.0;
  // window, order, delay_frames (sg_causal): odd window 3-121 frames; order 0 to window-1;
  // delay_frames 0 to (window-1)/2 (the frame evaluated, counted back from the newest).
  // Defaults 11, 2, 3.
  int window = 11, order = 2, delay_frames = 3;
  bool operator==(const FilterConfig&) const = default;
};

// smoothing.blink: the AU45 rule (model.md §9.2).
struct BlinkConfig {
  // enabled: binarise AU45 into [shoulder, peak, shoulder] blinks; false passes AU45 through.
  bool enabled = true;
  // threshold_mode: "midrange" (default, the paper: middle of the bundle's AU45 training range)
  // or "absolute" (threshold below, on the 0-5 AU scale).
  BlinkThresholdMode threshold_mode = BlinkThresholdMode::midrange;
  // threshold: AU45_r above which a blink starts, absolute mode. 0-5; default 1.2 (AED/ED; 2.0
  // suits the CGAN).
  double threshold = 1.2;
  // refractory_frames: frames after a blink that cannot start another. 0-3000; default 98.
  int refractory_frames = 98;
  // peak, shoulder: AU45_r of the blink's middle frame and of the frames either side. 0-5;
  // defaults 4 and 2.5.
  double peak = 4.0, shoulder = 2.5;
  bool operator==(const BlinkConfig&) const = default;
};

struct SmoothingConfig {
  // smoothing.mode: "causal" (default: the per-group filters below) or "none" (no filter; the
  // blink rule still applies if enabled).
  SmoothingMode mode = SmoothingMode::causal;
  // Defaults = core::CausalSmoothing::defaults(): butter2 at 2.2 / 3.0 / 3.4 / 7.0 Hz, face none.
  FilterConfig head{FilterKind::butter2, 2.2};
  FilterConfig gaze{FilterKind::butter2, 3.0};
  FilterConfig eyebrows{FilterKind::butter2, 3.4};
  FilterConfig mouth{FilterKind::butter2, 7.0};
  FilterConfig face{FilterKind::none, 2.0};
  BlinkConfig blink;
  bool operator==(const SmoothingConfig&) const = default;
};

// ---- source --------------------------------------------------------------------------------

enum class SourceMode { automatic, mic, file, none };  // JSON "auto" | "mic" | "file" | "none"

struct MicConfig {
  // source.mic.enabled: the microphone may be used (mode "auto" or "mic"). Default true.
  bool enabled = true;
  // source.mic.device: PortAudio input device, by name or index ("3"); "" (default) = the
  // system's default input device. At most 256 bytes, no control characters.
  std::string device;
  // source.mic.sample_rate: capture rate in Hz; 0 (default) = the device's default rate, else
  // 8000-192000.
  int sample_rate = 0;
  // source.mic.reopen_backoff_s: wait before re-opening a lost device, doubling after each failed
  // attempt up to reopen_backoff_max_s. Seconds, 0.1-3600; defaults 1 and 30 (max ≥ initial).
  double reopen_backoff_s = 1.0;
  double reopen_backoff_max_s = 30.0;
  bool operator==(const MicConfig&) const = default;
};

struct FileSourceConfig {
  // source.file.path: an audio file (anything libsndfile reads) played as the local stream in
  // place of the mic; "" = none (default). Must be a readable file, checked at load. At most
  // 4096 bytes.
  std::string path;
  // source.file.loop: restart at the end (default true) or end the stream (`end` reason stop).
  bool loop = true;
  // source.file.paced: real-time pacing like a microphone (default true), or as fast as the
  // pipeline runs (false; then loop must be false).
  bool paced = true;
  bool operator==(const FileSourceConfig&) const = default;
};

struct SourceConfig {
  // source.mode, the daemon's local audio (network ingest is always available):
  //   "auto" (default): source.file.path if set; else the mic if mic.enabled and an input
  //           device exists; else fallback_file, looped and paced, if set; else none.
  //   "mic": the mic (mic.enabled must be true); no device is a start-up error.
  //   "file": source.file.path (must be set).
  //   "none": no local source.
  SourceMode mode = SourceMode::automatic;
  MicConfig mic;
  FileSourceConfig file;
  // source.fallback_file: the "auto" fallback; "" = none. Default the bundled sample speech.
  // Checked when it is used, not at load. At most 4096 bytes.
  std::string fallback_file = "models/samples/libri_sense_and_sensibility.wav";
  bool operator==(const SourceConfig&) const = default;
};

// ---- http, ws (protocols.md §2) ----------------------------------------------------------------

struct HttpConfig {
  // http.bind: listen address of HTTP + WebSocket: IPv4 or IPv6 literal (no brackets) or host
  // name. Default "127.0.0.1" (loopback only).
  std::string bind = "127.0.0.1";
  // http.port: TCP port 1-65535, or 0 = an ephemeral port chosen by the system (logged; for
  // tests). Default 8765.
  int port = 8765;
  // http.token: bearer token guarding /v1/* and /metrics; "" (default) = no token. Token
  // characters only (A-Z a-z 0-9 - . _ ~ + /, then optional trailing =), at most 1024; never
  // shown in errors or in to_json_redacted.
  std::string token;
  // http.token_file: a file holding the token (trailing whitespace ignored), read at load;
  // "" (default) = none. Not together with http.token.
  std::string token_file;
  // http.web_root: directory of the live viewer served at GET /; "" = no viewer. Default "web".
  std::string web_root = "web";
  // http.io_threads: threads running the io_context that serves every socket. 1-64; default 1.
  int io_threads = 1;

  // Not a key: the token in effect (http.token, or http.token_file's contents), set by
  // parse_config; empty = no token.
  std::string resolved_token;
  bool operator==(const HttpConfig&) const = default;
};

struct WsConfig {
  int max_clients = 16;             // ws.max_clients: WebSocket connections, 1-1024
  int max_ingest = 4;               // ws.max_ingest: open ingest streams, 0-1024 (0 = no ingest), ≤ max_clients
  int max_message_bytes = 65536;    // ws.max_message_bytes: largest client binary message, 1024-16777216
  int max_text_bytes = 4096;        // ws.max_text_bytes: largest client text message, 256-1048576
  double ping_interval_s = 10.0;    // ws.ping_interval_s: seconds between pings, 1-3600
  double dead_after_s = 30.0;       // ws.dead_after_s: a silent peer is dropped, s, 2-7200, > ping_interval_s
  double ingest_idle_s = 10.0;      // ws.ingest_idle_s: a stream without audio ends (idle), s, 0.5-3600
  double no_stream_close_s = 30.0;  // ws.no_stream_close_s: an ingest socket without stream closes, s, 1-3600
  int send_queue = 60;              // ws.send_queue: frames queued per client, 1-10000 (oldest dropped)
  double ingest_buffer_s = 10.0;    // ws.ingest_buffer_s: unprocessed audio before reading pauses, s, 0.5-300
  // ws.allowed_origins: Origins accepted besides localhost, 127.0.0.1 and [::1] (any port):
  // "http://host[:port]" or "https://host[:port]", no path; at most 64, no repeats. Default [].
  std::vector<std::string> allowed_origins;
  bool operator==(const WsConfig&) const = default;
};

// ---- UDP (protocols.md §3) ------------------------------------------------------------------

struct UdpOutConfig {
  bool enabled = false;  // udp_out.enabled: JSON frame datagrams (default off)
  // udp_out.targets: "host:port" destinations (port 1-65535), 1-16 when enabled, no repeats.
  std::vector<std::string> targets{"127.0.0.1:8766"};
  bool operator==(const UdpOutConfig&) const = default;
};

struct UdpInConfig {
  bool enabled = false;                // udp_in.enabled: binary audio ingest (default off)
  std::string bind = "127.0.0.1:8767";  // udp_in.bind: "host:port", port 0 = ephemeral
  int jitter_ms = 40;                  // udp_in.jitter_ms: reorder buffer, ms, 0-1000
  double max_gap_s = 1.0;              // udp_in.max_gap_s: a larger jump ends the stream (gap), s, 0.05-60, > jitter
  double idle_s = 2.0;                 // udp_in.idle_s: silence that ends a stream, s, 0.1-3600, > jitter
  int max_streams = 8;                 // udp_in.max_streams: concurrent UDP streams, 1-256
  bool operator==(const UdpInConfig&) const = default;
};

// ---- Greta (protocols.md §4) ----------------------------------------------------------------

enum class AuCMode { ones, threshold };  // JSON "ones" | "threshold"

struct GretaZmqConfig {
  bool enabled = true;                             // greta.zmq.enabled: the ZeroMQ PUB (default on)
  std::string endpoint = "tcp://127.0.0.1:5000";  // greta.zmq.endpoint: tcp://host:port or tcp://*:port
  double header_interval_s = 1.0;                  // greta.zmq.header_interval_s: HEADER repeat, s, 0.1-60
  AuCMode au_c = AuCMode::ones;                    // greta.zmq.au_c: AU*_c all 1, or 1 iff AU_r ≥ 1.0
  bool invert_gaze_y = false;                      // greta.zmq.invert_gaze_y: negate gaze_*_y, gaze_angle_y
  bool operator==(const GretaZmqConfig&) const = default;
};

struct GretaAsapConfig {
  bool enabled = false;                  // greta.asap.enabled: ASAP / MODIFF lines (default off)
  std::string connect = "127.0.0.1:4000";  // greta.asap.connect: Greta's server, host:port (MODIFF: 5561)
  double retry_s = 2.0;                  // greta.asap.retry_s: reconnect delay, s, 0.1-600
  bool operator==(const GretaAsapConfig&) const = default;
};

struct GretaConfig {
  GretaZmqConfig zmq;
  GretaAsapConfig asap;
  bool operator==(const GretaConfig&) const = default;
};

// ---- VMC (protocols.md §6) --------------------------------------------------------------------

enum class VmcEyes { bones, blendshapes, both };  // JSON names as written
enum class BlendshapeSet { arkit, vrm0 };         // JSON "arkit" | "vrm0"

struct BlendTarget {
  std::string shape;  // "shape" (required): blend shape name, printable ASCII without spaces, 1-64 bytes
  double gain = 1.0;  // "gain" (optional, default 1): w = clamp(gain·AU_r/5, 0, 1); 0-100
  bool operator==(const BlendTarget&) const = default;
};

// The 17 AU names used as vmc.au_map keys: AU01 ... AU45 (protocols.md §1.1 without "_r").
const std::vector<std::string>& au_names();
// protocols.md §6 "AU → ARKit" table.
std::map<std::string, std::vector<BlendTarget>> default_vmc_au_map();

struct BonePositions {
  // vmc.bone_pos.Head / LeftEye / RightEye: rest local positions [x, y, z] in m, each -10 to 10.
  std::array<double, 3> head{0.0, 0.09, 0.0};
  std::array<double, 3> left_eye{-0.03, 0.07, 0.05};
  std::array<double, 3> right_eye{0.03, 0.07, 0.05};
  bool operator==(const BonePositions&) const = default;
};

struct VmcConfig {
  bool enabled = false;                   // vmc.enabled: OSC/UDP to a VMC Marionette (default off)
  std::string target = "127.0.0.1:39539";  // vmc.target: host:port, port 1-65535
  bool bundle = true;                     // vmc.bundle: one OSC bundle per frame, or bare messages
  int max_datagram = 1400;                // vmc.max_datagram: bytes; larger bundles are split. 256-65507
  VmcEyes eyes = VmcEyes::bones;          // vmc.eyes: eye bones, eyeLook* blend shapes, or both
  BlendshapeSet blendshape_set = BlendshapeSet::arkit;  // vmc.blendshape_set: "arkit" or "vrm0" presets
  // vmc.au_map: AU name → [{"shape": name, "gain": g}, ...] (at most 16 per AU, shapes unique
  // per AU, case-insensitively), used with blendshape_set "arkit". AUs given replace their
  // default list ([] maps an AU to nothing); AUs not given keep the default.
  std::map<std::string, std::vector<BlendTarget>> au_map = default_vmc_au_map();
  BonePositions bone_pos;  // vmc.bone_pos
  bool operator==(const VmcConfig&) const = default;
};

// ---- files, outputs, log ------------------------------------------------------------------------

struct CsvOutConfig {
  // csv_out.dir: directory of the recordings <stream>-<epoch>.*.csv; "" (default) = none. Needed
  // by greta25 and openface. At most 4096 bytes.
  std::string dir;
  bool greta25 = false;   // csv_out.greta25: Greta's 25 fps 32-column CSV (protocols.md §4.2)
  bool openface = false;  // csv_out.openface: OpenFace 2.x 53-column CSV (protocols.md §5)
  bool operator==(const CsvOutConfig&) const = default;
};

struct OutputsConfig {
  // outputs.source: the stream the push outputs (UDP frames, ZeroMQ, VMC, ASAP) follow: "auto"
  // (default: the most recently started active ingest stream, else mic) or a stream id
  // [A-Za-z0-9_.-]{1,32}.
  std::string source = "auto";
  bool operator==(const OutputsConfig&) const = default;
};

enum class LogLevel { trace, debug, info, warn, error };
enum class LogTarget { standard_error, journal };  // JSON "stderr" | "journal"

struct LogConfig {
  LogLevel level = LogLevel::info;               // log.level
  LogTarget target = LogTarget::standard_error;  // log.target
  bool operator==(const LogConfig&) const = default;
};

// ---- the whole configuration ----------------------------------------------------------------------

struct DaemonConfig {
  // model: a model bundle directory (model.md §8), or "rules" for the rule-based teacher (a
  // bundle directory named rules is "./rules"). Non-empty, at most 4096 bytes; default
  // "models/default". The bundle itself is checked when it is loaded, not here.
  std::string model = "models/default";
  InferenceConfig inference;
  SmoothingConfig smoothing;
  SourceConfig source;
  HttpConfig http;
  WsConfig ws;
  UdpOutConfig udp_out;
  UdpInConfig udp_in;
  GretaConfig greta;
  VmcConfig vmc;
  CsvOutConfig csv_out;
  OutputsConfig outputs;
  LogConfig log;

  bool uses_rules() const { return model == "rules"; }
  bool operator==(const DaemonConfig&) const = default;
};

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
// One line per interface: what listens where, what is sent where, and what is off, flagging
// non-loopback listeners; for the start-up log.
std::string describe_binds(const DaemonConfig& c);

// JSON names of the enums.
const char* to_string(StochasticMode v);
const char* to_string(StitchWeights v);
const char* to_string(FilterKind v);
const char* to_string(SmoothingMode v);
const char* to_string(BlinkThresholdMode v);
const char* to_string(SourceMode v);
const char* to_string(AuCMode v);
const char* to_string(VmcEyes v);
const char* to_string(BlendshapeSet v);
const char* to_string(LogLevel v);
const char* to_string(LogTarget v);

}  // namespace behave::config
