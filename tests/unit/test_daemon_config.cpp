// The daemon's JSON configuration (config/include/behave/config/daemon_config.hpp): defaults,
// the example file, round trips, located errors, and random mutations that must never crash.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <algorithm>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>

#include "behave/config/daemon_config.hpp"
#include "behave/net/addresses.hpp"

#ifndef BEHAVE_SOURCE_DIR
#error "BEHAVE_SOURCE_DIR must name the repository root"
#endif

using namespace behave::config;
using namespace behave::net;
using behave::core::closest_match;
using behave::core::parse_json;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const char* const kSrc = "behaved.json";

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string parse_error(const json& j) { return error_of([&] { parse_config(j, kSrc); }); }

// A document with one value set by JSON pointer, e.g. with("/ws/max_clients", 0).
json with(const std::string& pointer, const json& value, json base = json::object()) {
  base[json::json_pointer(pointer)] = value;
  return base;
}

std::string read_file(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A private scratch directory, removed at exit.
struct TempDir {
  fs::path dir;
  TempDir() {
    dir = fs::temp_directory_path() / ("behave_cfg_test_" + std::to_string(::getpid()));
    fs::create_directories(dir);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  std::string write(const std::string& name, const std::string& content) const {
    const auto p = dir / name;
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
  }
};

// Every leaf (scalar or array) of a document, by JSON pointer; au_map counts as one leaf.
void leaves(const json& j, const std::string& at, std::vector<std::string>& out) {
  if (j.is_object() && at != "/vmc/au_map") {
    for (auto it = j.begin(); it != j.end(); ++it) leaves(*it, at + "/" + it.key(), out);
  } else {
    out.push_back(at);
  }
}
std::vector<std::string> leaves(const json& j) {
  std::vector<std::string> out;
  leaves(j, "", out);
  return out;
}

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "in: " << (haystack) << "\nexpected: " << (needle)

}  // namespace

// ---- defaults ---------------------------------------------------------------------------------

TEST(DaemonConfigDefaults, EqualTheDocumentedValues) {
  const DaemonConfig c;
  EXPECT_EQ(c.model, "models/default");
  EXPECT_FALSE(c.uses_rules());
  EXPECT_EQ(c.inference.stochastic, behave::core::Stochastic::none);
  EXPECT_EQ(c.inference.seed, 0u);
  EXPECT_EQ(c.scheduling.workers, 0);  // the cores / torch_threads
  EXPECT_EQ(c.scheduling.torch_threads, 1);
  EXPECT_EQ(c.scheduling.batch_max, 16);
  EXPECT_EQ(to_json(c)["inference"]["lookahead_ms"], 0);
  EXPECT_EQ(c.windows.lookahead_frames, 0);
  EXPECT_EQ(c.windows.hop_frames, 9);
  EXPECT_EQ(c.windows.weights, behave::core::WindowOptions::Weights::uniform);
  // core::CausalSmoothing::defaults(): butter2 2.2 / 3.0 / 3.4 / 7.0 Hz, face none; BlinkRule.
  EXPECT_EQ(c.smoothing.mode, behave::core::CausalSmoothing::Mode::causal);
  EXPECT_EQ(c.smoothing.head.kind, behave::core::CausalFilterSpec::Kind::butter2);
  EXPECT_EQ(c.smoothing.head.cutoff_hz, 2.2);
  EXPECT_EQ(c.smoothing.gaze.cutoff_hz, 3.0);
  EXPECT_EQ(c.smoothing.eyebrows.cutoff_hz, 3.4);
  EXPECT_EQ(c.smoothing.mouth.cutoff_hz, 7.0);
  EXPECT_EQ(c.smoothing.face.kind, behave::core::CausalFilterSpec::Kind::none);
  EXPECT_EQ(c.smoothing.head.min_cutoff_hz, 1.0);
  EXPECT_EQ(c.smoothing.head.beta, 0.0);
  EXPECT_EQ(c.smoothing.head.d_cutoff_hz, 1.0);
  EXPECT_EQ(c.smoothing.head.window, 11);
  EXPECT_EQ(c.smoothing.head.order, 2);
  EXPECT_EQ(c.smoothing.head.delay_frames, 3);
  EXPECT_TRUE(c.smoothing.blink.enabled);
  EXPECT_EQ(c.smoothing.blink.mode, behave::core::BlinkRule::Mode::midrange);
  EXPECT_EQ(c.smoothing.blink.threshold, 1.2);
  EXPECT_EQ(c.smoothing.blink.refractory_frames, 98);
  EXPECT_EQ(c.smoothing.blink.peak, 4.0);
  EXPECT_EQ(c.smoothing.blink.shoulder, 2.5);
  EXPECT_EQ(c.source.mode, SourceMode::automatic);
  EXPECT_TRUE(c.source.mic.enabled);
  EXPECT_EQ(c.source.mic.device, "");
  EXPECT_EQ(c.source.mic.sample_rate, 0);
  EXPECT_EQ(c.source.mic.reopen_backoff_s, 0.25);
  EXPECT_EQ(c.source.mic.reopen_backoff_max_s, 0.5);
  EXPECT_EQ(c.source.file.path, "");
  EXPECT_TRUE(c.source.file.loop);
  EXPECT_TRUE(c.source.file.paced);
  EXPECT_EQ(c.source.fallback_file, "models/samples/libri_sense_and_sensibility.wav");
  EXPECT_EQ(c.http.bind, "127.0.0.1");
  EXPECT_EQ(c.http.port, 8765);
  EXPECT_EQ(c.token.token, "");
  EXPECT_EQ(c.token.token_file, "");
  EXPECT_EQ(c.http.token, "");
  EXPECT_EQ(c.http.web_root, "web");
  EXPECT_EQ(c.http.io_threads, 1);
  EXPECT_EQ(c.http.max_clients, 16);
  EXPECT_EQ(c.http.max_ingest, 4);
  EXPECT_EQ(c.http.max_message_bytes, 65536);
  EXPECT_EQ(c.http.max_text_bytes, 4096);
  EXPECT_EQ(c.http.ping_interval_s, 10.0);
  EXPECT_EQ(c.http.dead_after_s, 30.0);
  EXPECT_EQ(c.http.ingest_idle_s, 10.0);
  EXPECT_EQ(c.http.no_stream_close_s, 30.0);
  EXPECT_EQ(c.http.send_queue, 60);
  EXPECT_EQ(c.http.ingest_buffer_s, 10.0);
  EXPECT_TRUE(c.http.allowed_origins.empty());
  EXPECT_FALSE(c.udp_out.enabled);
  EXPECT_EQ(c.udp_out.targets, std::vector<std::string>{"127.0.0.1:8766"});
  EXPECT_FALSE(c.udp_in.enabled);
  EXPECT_EQ(c.udp_in.bind, "127.0.0.1:8767");
  EXPECT_EQ(c.udp_in.jitter_ms, 40);
  EXPECT_EQ(c.udp_in.max_gap_s, 1.0);
  EXPECT_EQ(c.udp_in.idle_s, 2.0);
  EXPECT_EQ(c.udp_in.max_streams, 8);
  EXPECT_TRUE(c.greta_zmq.enabled);
  EXPECT_EQ(c.greta_zmq.endpoint, "tcp://127.0.0.1:5000");
  EXPECT_EQ(c.greta_zmq.header_interval_s, 1.0);
  EXPECT_EQ(c.greta_zmq.au_c, behave::net::GretaAuC::ones);
  EXPECT_FALSE(c.greta_zmq.invert_gaze_y);
  EXPECT_FALSE(c.greta_asap.enabled);
  EXPECT_EQ(c.greta_asap.connect, "127.0.0.1:4000");
  EXPECT_EQ(c.greta_asap.retry_s, 2.0);
  EXPECT_FALSE(c.vmc.enabled);
  EXPECT_EQ(c.vmc.target, "127.0.0.1:39539");
  EXPECT_TRUE(c.vmc.bundle);
  EXPECT_EQ(c.vmc.max_datagram, 1400);
  EXPECT_EQ(c.vmc.eyes, behave::net::VmcEyes::bones);
  EXPECT_EQ(c.vmc.blendshape_set, behave::net::VmcBlendshapeSet::arkit);
  EXPECT_EQ((c.vmc.head_pos), (std::array<double, 3>{0.0, 0.09, 0.0}));
  EXPECT_EQ((c.vmc.left_eye_pos), (std::array<double, 3>{-0.03, 0.07, 0.05}));
  EXPECT_EQ((c.vmc.right_eye_pos), (std::array<double, 3>{0.03, 0.07, 0.05}));
  EXPECT_EQ(c.csv_out.dir, "");
  EXPECT_FALSE(c.csv_out.greta25);
  EXPECT_FALSE(c.csv_out.openface);
  EXPECT_EQ(c.outputs.source, "auto");
  EXPECT_EQ(c.log.level, LogLevel::info);
  EXPECT_EQ(c.log.target, LogTarget::standard_error);
}

TEST(DaemonConfigDefaults, AuMapIsTheProtocolTable) {
  using behave::net::VmcAuTarget;
  const auto& table = behave::net::default_vmc_au_map(behave::net::VmcBlendshapeSet::arkit);
  EXPECT_EQ(DaemonConfig{}.vmc.au_map, table);
  // The targets of one AU, in order.
  auto of = [&](const std::string& au) {
    std::vector<std::pair<std::string, double>> v;
    for (const VmcAuTarget& t : table)
      if (t.au == au) v.emplace_back(t.shape, t.gain);
    return v;
  };
  for (const auto& au : behave::net::vmc_au_names()) EXPECT_FALSE(of(au).empty()) << au;
  using V = std::vector<std::pair<std::string, double>>;
  EXPECT_EQ(of("AU01"), (V{{"browInnerUp", 1.0}}));
  EXPECT_EQ(of("AU17"), (V{{"mouthShrugLower", 1.0}, {"mouthShrugUpper", 0.3}}));
  EXPECT_EQ(of("AU23"), (V{{"mouthPressLeft", 0.5}, {"mouthPressRight", 0.5}}));
  EXPECT_EQ(of("AU25"), (V{{"mouthLowerDownLeft", 0.3}, {"mouthLowerDownRight", 0.3}}));
  EXPECT_EQ(of("AU26"), (V{{"jawOpen", 1.0}}));
  EXPECT_EQ(of("AU45"), (V{{"eyeBlinkLeft", 1.67}, {"eyeBlinkRight", 1.67}}));
  EXPECT_EQ(of("AU12"), (V{{"mouthSmileLeft", 1.0}, {"mouthSmileRight", 1.0}}));
}

TEST(DaemonConfigDefaults, EmptyObjectGivesTheDefaults) {
  EXPECT_EQ(parse_config(json::object(), kSrc), DaemonConfig{});
  EXPECT_EQ(parse_config(json::parse(R"({"ws":{},"greta":{"zmq":{}}})"), kSrc), DaemonConfig{});
}

TEST(DaemonConfigDefaults, DefaultTextParsesBackToTheDefaults) {
  const std::string text = default_config_text();
  EXPECT_EQ(text.back(), '\n');
  const json j = parse_json(text, "default");
  EXPECT_EQ(parse_config(j, "default"), DaemonConfig{});
  EXPECT_EQ(j, to_json(DaemonConfig{}));
  // Keys in schema order, not alphabetical.
  EXPECT_LT(text.find("\"model\""), text.find("\"inference\""));
  EXPECT_LT(text.find("\"http\""), text.find("\"ws\""));
}

TEST(DaemonConfigDefaults, ExampleFileEqualsTheDefaults) {
  const std::string path = std::string(BEHAVE_SOURCE_DIR) + "/systemd/behaved.example.json";
  EXPECT_EQ(load_config(path), DaemonConfig{});
  // Byte for byte what `behaved --print-default-config` prints, so the two cannot drift.
  EXPECT_EQ(read_file(path), default_config_text())
      << path << " is stale: regenerate it with `build/bin/behaved --print-default-config > systemd/behaved.example.json`";
}

TEST(DaemonConfigDefaults, EveryKeyIsDocumentedInTheReference) {
  const std::string ref = configuration_reference();
  for (const auto& p : leaves(to_json(DaemonConfig{}))) {
    std::string dotted = p.substr(1);
    std::replace(dotted.begin(), dotted.end(), '/', '.');
    EXPECT_CONTAINS(ref, "| `" + dotted + "` |");
  }
  for (const auto& f : daemon_schema().fields()) {
    EXPECT_FALSE(f.doc.empty()) << behave::core::schema::join(f.path) << " has no description";
    EXPECT_FALSE(f.allowed.empty()) << behave::core::schema::join(f.path) << " says nothing of what is allowed";
  }
}

// The generated files are current: docs/configuration.md is configuration_reference() and
// systemd/behaved.example.json is default_config_text() (see ExampleFileEqualsTheDefaults).
TEST(DaemonConfigDefaults, ReferenceDocumentIsCurrent) {
  const std::string path = std::string(BEHAVE_SOURCE_DIR) + "/docs/configuration.md";
  EXPECT_EQ(read_file(path), configuration_reference())
      << path << " is stale: regenerate it with `build/bin/behaved --print-config-reference > docs/configuration.md`";
}

// ---- round trip -------------------------------------------------------------------------------

TEST(DaemonConfigRoundTrip, EveryValueChanged) {
  TempDir tmp;
  const std::string token_file = tmp.write("token", "s3cr3t-Token_1.~+/==\n");
  const std::string audio = tmp.write("speech.wav", "RIFF");
  const json changed = {
      {"model", "models/other.behave"},
      {"inference",
       {{"stochastic", "dropout"}, {"seed", 123456789012345}, {"workers", 3}, {"torch_threads", 2}, {"batch_max", 4},
        {"lookahead_ms", 500}, {"hop_frames", 6}, {"weights", "hann"}}},
      {"smoothing",
       {{"mode", "none"},
        {"align", true},
        {"head", {{"filter", "one_euro"}, {"cutoff_hz", 1.5}, {"min_cutoff_hz", 0.8}, {"beta", 0.02}, {"d_cutoff_hz", 1.2},
                  {"window", 7}, {"order", 3}, {"delay_frames", 2}}},
        {"gaze", {{"filter", "sg_causal"}, {"cutoff_hz", 2.5}, {"min_cutoff_hz", 0.5}, {"beta", 1.0}, {"d_cutoff_hz", 2.0},
                  {"window", 15}, {"order", 4}, {"delay_frames", 7}}},
        {"eyebrows", {{"filter", "none"}, {"cutoff_hz", 4.0}, {"min_cutoff_hz", 2.0}, {"beta", 0.5}, {"d_cutoff_hz", 3.0},
                      {"window", 9}, {"order", 1}, {"delay_frames", 1}}},
        {"mouth", {{"filter", "one_euro"}, {"cutoff_hz", 6.0}, {"min_cutoff_hz", 3.0}, {"beta", 0.1}, {"d_cutoff_hz", 0.5},
                   {"window", 5}, {"order", 0}, {"delay_frames", 0}}},
        {"face", {{"filter", "butter2"}, {"cutoff_hz", 5.0}, {"min_cutoff_hz", 1.5}, {"beta", 2.0}, {"d_cutoff_hz", 1.5},
                  {"window", 21}, {"order", 5}, {"delay_frames", 10}}},
        {"blink",
         {{"enabled", false}, {"threshold_mode", "absolute"}, {"threshold", 2.0}, {"refractory_frames", 30},
          {"peak", 3.5}, {"shoulder", 2.0}}}}},
      {"source",
       {{"mode", "file"},
        {"mic", {{"enabled", false}, {"device", "hw:1,0"}, {"sample_rate", 48000}, {"reopen_backoff_s", 0.3},
                 {"reopen_backoff_max_s", 10.0}}},
        {"file", {{"path", audio}, {"loop", false}, {"paced", false}}},
        {"fallback_file", ""}}},
      {"http",
       {{"bind", "::1"}, {"port", 9000}, {"token", ""}, {"token_file", token_file}, {"web_root", "/usr/share/behave/web"},
        {"io_threads", 2}}},
      {"ws",
       {{"max_clients", 32}, {"max_ingest", 8}, {"max_message_bytes", 131072}, {"max_text_bytes", 8192},
        {"ping_interval_s", 5.0}, {"dead_after_s", 15.0}, {"ingest_idle_s", 20.0}, {"no_stream_close_s", 60.0},
        {"send_queue", 120}, {"ingest_buffer_s", 5.0},
        {"allowed_origins", {"https://example.com", "http://[::1]:3000", "http://studio.local:8080"}}}},
      {"udp_out", {{"enabled", true}, {"targets", {"192.168.1.20:8766", "[fe80::1]:9000", "renderer.lan:7000"}}}},
      {"udp_in",
       {{"enabled", true}, {"bind", "0.0.0.0:0"}, {"jitter_ms", 80}, {"max_gap_s", 2.5}, {"idle_s", 5.0},
        {"max_streams", 16}}},
      {"greta",
       {{"zmq", {{"enabled", false}, {"endpoint", "tcp://*:5001"}, {"header_interval_s", 2.0}, {"au_c", "threshold"},
                 {"invert_gaze_y", true}}},
        {"asap", {{"enabled", true}, {"connect", "greta-host:5561"}, {"retry_s", 5.0}}}}},
      {"vmc",
       {{"enabled", true}, {"target", "10.0.0.5:39540"}, {"bundle", false}, {"max_datagram", 9000}, {"eyes", "both"},
        {"blendshape_set", "vrm0"},
        {"au_map", json::object()},
        {"bone_pos", {{"Head", {0.0, 0.1, 0.01}}, {"LeftEye", {-0.032, 0.06, 0.04}}, {"RightEye", {0.032, 0.06, 0.04}}}}}},
      {"csv_out", {{"dir", "/var/lib/behave/csv"}, {"greta25", true}, {"openface", true}}},
      {"outputs", {{"source", "tts"}}},
      {"shutdown", {{"drain_s", 12.5}}},
      {"conversation",
       {{"enabled", false}, {"partner", "mic"}, {"partner_streams", {"mic", "caller"}},
        {"style", {{"oac", 0.5}, {"spc", -0.5}, {"tmp", 0.25}, {"fld", 1}, {"pwr", -1}, {"rep", 0.75}, {"head", 0.5}, {"gaze", 2},
                   {"eyebrows", 1.5}, {"mouth", 0}, {"blink", 0.25}}}}},
      {"log", {{"level", "debug"}, {"target", "journal"}}},
  };
  json full = changed;
  for (const auto& au : behave::net::vmc_au_names()) full["vmc"]["au_map"][au] = json::array({{{"shape", "x" + au}, {"gain", 0.25}}});
  full["vmc"]["au_map"]["AU12"] = json::array({{{"shape", "Fcl_MTH_Joy"}, {"gain", 1.5}}, {{"shape", "smile"}, {"gain", 0.0}}});
  full["vmc"]["au_map"]["AU09"] = json::array();

  // The test covers every key, and each differs from its default (http.token aside: token and
  // token_file cannot both be set, and it has its own test).
  const json defaults = to_json(DaemonConfig{});
  EXPECT_EQ(leaves(full), leaves(defaults));
  for (const auto& p : leaves(defaults)) {
    if (p == "/http/token") continue;
    EXPECT_NE(full[json::json_pointer(p)], defaults[json::json_pointer(p)]) << p << " is not changed by the test";
  }

  const DaemonConfig c = parse_config(full, kSrc);
  EXPECT_EQ(to_json(c), full);
  EXPECT_EQ(parse_config(to_json(c), kSrc), c);
  EXPECT_EQ(c.http.token, "s3cr3t-Token_1.~+/==");
  EXPECT_EQ(c.windows.lookahead_frames, 15);
  EXPECT_EQ(c.smoothing.gaze.kind, behave::core::CausalFilterSpec::Kind::sg_causal);
  EXPECT_EQ(c.source.mode, SourceMode::file);
  EXPECT_EQ(c.log.target, LogTarget::journal);
  EXPECT_TRUE(std::none_of(c.vmc.au_map.begin(), c.vmc.au_map.end(), [](const auto& t) { return t.au == "AU09"; }));
  const auto au12 = std::find_if(c.vmc.au_map.begin(), c.vmc.au_map.end(), [](const auto& t) { return t.au == "AU12"; });
  ASSERT_NE(au12, c.vmc.au_map.end());
  EXPECT_EQ(au12->shape, "Fcl_MTH_Joy");

  // The same through a file.
  const std::string file = tmp.write("behaved.json", to_json(c).dump(2));
  EXPECT_EQ(load_config(file), c);
}

TEST(DaemonConfigRoundTrip, PartialDocumentsAreNormalised) {
  const json x = json::parse(R"({"http":{"port":9001},"vmc":{"au_map":{"AU26":[{"shape":"A"}]}}})");
  const DaemonConfig c = parse_config(x, kSrc);
  json expected = to_json(DaemonConfig{});
  expected["http"]["port"] = 9001;
  expected["vmc"]["au_map"]["AU26"] = json::array({{{"shape", "A"}, {"gain", 1.0}}});
  EXPECT_EQ(to_json(c), expected);
  // Other AUs keep the table.
  auto au12 = [](const std::vector<behave::net::VmcAuTarget>& m) {
    std::vector<behave::net::VmcAuTarget> v;
    for (const auto& t : m)
      if (t.au == "AU12") v.push_back(t);
    return v;
  };
  EXPECT_EQ(au12(c.vmc.au_map), au12(behave::net::default_vmc_au_map(behave::net::VmcBlendshapeSet::arkit)));
  EXPECT_EQ(au12(c.vmc.au_map).size(), 2u);
}

TEST(DaemonConfigRoundTrip, TokenAndRedaction) {
  const DaemonConfig c = parse_config(with("/http/token", "abc.DEF-123"), kSrc);
  EXPECT_EQ(c.http.token, "abc.DEF-123");
  EXPECT_EQ(to_json(c)["http"]["token"], "abc.DEF-123");
  EXPECT_EQ(parse_config(to_json(c), kSrc), c);
  const std::string logged = to_json_redacted(c).dump();
  EXPECT_EQ(logged.find("abc.DEF-123"), std::string::npos);
  EXPECT_CONTAINS(logged, "<redacted>");
  EXPECT_EQ(to_json_redacted(DaemonConfig{})["http"]["token"], "");
}

TEST(DaemonConfigRoundTrip, ValidBoundaryValues) {
  for (const auto& [p, v] : std::vector<std::pair<std::string, json>>{
           {"/http/port", 0},
           {"/http/port", 65535},
           {"/http/bind", "0.0.0.0"},
           {"/http/bind", "::"},
           {"/ws/max_clients", 1024},
           {"/ws/max_ingest", 0},
           {"/udp_in/bind", "[::1]:0"},
           {"/udp_out/targets", json::array()},
           {"/greta/zmq/endpoint", "tcp://[::1]:5000"},
           {"/greta/zmq/endpoint", "tcp://127.0.0.1:65535"},
           {"/outputs/source", "tts-1.a_B"},
           {"/outputs/source", std::string(32, 'x')},
           {"/inference/seed", 9223372036854775807LL},
           {"/inference/lookahead_ms", 3700},
           {"/source/mic/sample_rate", 8000},
           {"/smoothing/head/cutoff_hz", 14.99},
           {"/model", "rules"},
       }) {
    const json j = with(p, v);
    const std::string e = parse_error(j);
    EXPECT_EQ(e, "") << p << " = " << v.dump();
    if (e.empty()) {
      EXPECT_EQ(to_json(parse_config(j, kSrc))[json::json_pointer(p)], v) << p;
    }
  }
  // The rule teacher has no window, so the look-ahead limit of the model does not apply.
  json rules = with("/model", "rules");
  rules["inference"]["lookahead_ms"] = 4000;
  EXPECT_EQ(parse_error(rules), "");
}

// ---- errors -----------------------------------------------------------------------------------

TEST(DaemonConfigErrors, UnknownKeysNameThePathAndSuggest) {
  EXPECT_CONTAINS(parse_error(with("/ws/max_client", 5)),
                  "behaved.json: ws.max_client: unknown key; did you mean \"max_clients\"? (allowed here: ");
  EXPECT_CONTAINS(parse_error(with("/htpp", json::object())), "behaved.json: htpp: unknown key; did you mean \"http\"?");
  EXPECT_CONTAINS(parse_error(with("/greta/zmq/endpiont", "tcp://*:5000")),
                  "greta.zmq.endpiont: unknown key; did you mean \"endpoint\"?");
  EXPECT_CONTAINS(parse_error(with("/smoothing/head/cutoff", 2.0)), "smoothing.head.cutoff: unknown key; did you mean \"cutoff_hz\"?");
  EXPECT_CONTAINS(parse_error(with("/vmc/bone_pos/head", json::array({0, 0, 0}))),
                  "vmc.bone_pos.head: unknown key; did you mean \"Head\"?");
  const std::string far = parse_error(with("/ws/zzzzzzzz", 1));
  EXPECT_CONTAINS(far, "behaved.json: ws.zzzzzzzz: unknown key (allowed here: ");
  EXPECT_CONTAINS(far, "max_clients");
  EXPECT_EQ(far.find("did you mean"), std::string::npos);
  EXPECT_CONTAINS(parse_error(with("/vmc/au_map/AU12_r", json::array())),
                  "behaved.json: vmc.au_map.AU12_r: unknown AU; did you mean \"AU12\"?");
  EXPECT_CONTAINS(parse_error(with("/vmc/au_map/AU26", json::array({{{"shape", "jawOpen"}, {"gian", 1}}}))),
                  "vmc.au_map.AU26[0].gian: unknown key; did you mean \"gain\"?");
}

TEST(DaemonConfigErrors, WrongTypes) {
  EXPECT_EQ(parse_error(with("/http/port", "8765")), "behaved.json: http.port = \"8765\": must be an integer 0-65535");
  EXPECT_EQ(parse_error(with("/udp_out/enabled", "yes")), "behaved.json: udp_out.enabled = \"yes\": must be true or false");
  EXPECT_EQ(parse_error(with("/ws", 5)), "behaved.json: ws = 5: must be an object");
  EXPECT_EQ(parse_error(with("/ws/send_queue", 1.5)), "behaved.json: ws.send_queue = 1.5: must be an integer 1-10000");
  EXPECT_EQ(parse_error(with("/ws/ping_interval_s", nullptr)),
            "behaved.json: ws.ping_interval_s = null: must be a number 0.05 to 3600");
  EXPECT_EQ(parse_error(with("/model", 7)), "behaved.json: model = 7: must be a string");
  EXPECT_EQ(parse_error(with("/ws/allowed_origins", "https://a.b")),
            "behaved.json: ws.allowed_origins = \"https://a.b\": must be an array of strings");
  EXPECT_EQ(parse_error(with("/udp_out/targets", json::array({"127.0.0.1:1", 5}))),
            "behaved.json: udp_out.targets[1] = 5: must be a string");
  EXPECT_CONTAINS(parse_error(with("/vmc/bone_pos/Head", json::array({0, 0}))),
                  "behaved.json: vmc.bone_pos.Head = [0,0]: must be an array of 3 numbers -10 to 10");
  EXPECT_EQ(parse_error(with("/vmc/bone_pos/Head", json::array({0, "a", 0}))),
            "behaved.json: vmc.bone_pos.Head[1] = \"a\": must be a number -10 to 10");
  EXPECT_CONTAINS(parse_error(with("/vmc/au_map", json::array())), "behaved.json: vmc.au_map = []: must be an object");
  EXPECT_CONTAINS(parse_error(with("/vmc/au_map/AU01", json::object())), "behaved.json: vmc.au_map.AU01 = {}: must be an array");
  EXPECT_EQ(parse_error(with("/vmc/au_map/AU01", json::array({1}))), "behaved.json: vmc.au_map.AU01[0] = 1: must be an object");
  EXPECT_EQ(parse_error(with("/vmc/au_map/AU01", json::array({{{"gain", 1}}}))),
            "behaved.json: vmc.au_map.AU01[0].shape: missing (each target needs a shape name)");
  EXPECT_EQ(parse_error(with("/log/level", 3)), "behaved.json: log.level = 3: must be one of \"trace\", \"debug\", \"info\", \"warn\", \"error\"");
}

TEST(DaemonConfigErrors, OutOfRange) {
  EXPECT_EQ(parse_error(with("/ws/max_clients", 0)), "behaved.json: ws.max_clients = 0: must be 1-1024");
  EXPECT_EQ(parse_error(with("/http/port", 70000)), "behaved.json: http.port = 70000: must be 0-65535");
  EXPECT_EQ(parse_error(with("/inference/hop_frames", 121)), "behaved.json: inference.hop_frames = 121: must be 1-120");
  EXPECT_EQ(parse_error(with("/inference/workers", -1)), "behaved.json: inference.workers = -1: must be 0-64");
  EXPECT_EQ(parse_error(with("/inference/seed", -1)), "behaved.json: inference.seed = -1: must be 0-9223372036854775807");
  EXPECT_EQ(parse_error(with("/inference/seed", 18446744073709551615ULL)),
            "behaved.json: inference.seed = 18446744073709551615: must be 0-9223372036854775807");
  EXPECT_EQ(parse_error(with("/inference/lookahead_ms", 4001)), "behaved.json: inference.lookahead_ms = 4001: must be 0-4000");
  EXPECT_EQ(parse_error(with("/udp_in/max_gap_s", 0)), "behaved.json: udp_in.max_gap_s = 0: must be 0.05 to 60");
  EXPECT_EQ(parse_error(with("/vmc/max_datagram", 70000)), "behaved.json: vmc.max_datagram = 70000: must be 256-65507");
  EXPECT_EQ(parse_error(with("/ws/max_message_bytes", 100)), "behaved.json: ws.max_message_bytes = 100: must be 1024-16777216");
  EXPECT_EQ(parse_error(with("/smoothing/blink/threshold", 5.5)), "behaved.json: smoothing.blink.threshold = 5.5: must be 0 to 5");
  EXPECT_EQ(parse_error(with("/shutdown/drain_s", -1)), "behaved.json: shutdown.drain_s = -1: must be 0 to 3600");
  EXPECT_EQ(parse_error(with("/shutdown/drain_s", 3601)), "behaved.json: shutdown.drain_s = 3601: must be 0 to 3600");
  EXPECT_EQ(parse_error(with("/conversation/style/spc", 1.5)), "behaved.json: conversation.style.spc = 1.5: must be -1 to 1");
  EXPECT_EQ(parse_error(with("/conversation/style/mouth", -0.5)), "behaved.json: conversation.style.mouth = -0.5: must be 0 to 2");
  EXPECT_NE(parse_error(with("/conversation/partner", "a b")).find("conversation.partner = \"a b\""), std::string::npos);
  EXPECT_NE(parse_error(with("/conversation/partner_streams", json::array({"mic", "mic"}))).find("listed twice"), std::string::npos);
  EXPECT_NE(parse_error(with("/conversation/style/speed", 1)).find("unknown key"), std::string::npos);
  EXPECT_EQ(parse_error(with("/smoothing/head/cutoff_hz", 15)),
            "behaved.json: smoothing.head.cutoff_hz = 15: must be a number above 0 and below 15 (half the 30 fps frame rate)");
  EXPECT_CONTAINS(parse_error(with("/smoothing/gaze/min_cutoff_hz", 0)), "smoothing.gaze.min_cutoff_hz = 0: must be a number above 0");
  EXPECT_EQ(parse_error(with("/smoothing/face/window", 10)), "behaved.json: smoothing.face.window = 10: must be odd, 3-121");
  EXPECT_EQ(parse_error(with("/source/mic/sample_rate", 4000)),
            "behaved.json: source.mic.sample_rate = 4000: must be 0 (the device's default) or 8000-192000");
  EXPECT_EQ(parse_error(with("/vmc/au_map/AU12", json::array({{{"shape", "mouthSmileLeft"}, {"gain", -0.5}}}))),
            "behaved.json: vmc.au_map.AU12[0].gain = -0.5: must be 0 to 100");
  EXPECT_EQ(parse_error(with("/vmc/bone_pos/LeftEye", json::array({0, 11, 0}))),
            "behaved.json: vmc.bone_pos.LeftEye[1] = 11: must be -10 to 10");
}

TEST(DaemonConfigErrors, BadEndpoints) {
  struct Case {
    std::string pointer;
    json value;
    std::string expected;
  };
  for (const auto& c : std::vector<Case>{
           {"/udp_out/targets", json::array({"127.0.0.1"}), "udp_out.targets[0] = \"127.0.0.1\": no port; expected host:port"},
           {"/udp_out/targets", json::array({"::1:8766"}), "udp_out.targets[0] = \"::1:8766\": an IPv6 address needs brackets, e.g. [::1]:8766"},
           {"/udp_out/targets", json::array({"127.0.0.1:0"}), "udp_out.targets[0] = \"127.0.0.1:0\": the port must be 1-65535 (0, an ephemeral port, is not allowed here)"},
           {"/udp_out/targets", json::array({"127.0.0.1:65536"}), "udp_out.targets[0] = \"127.0.0.1:65536\": the port 65536 must be 1-65535"},
           {"/udp_out/targets", json::array({"127.0.0.1:x"}), "the port \"x\" must be a decimal number 1-65535"},
           {"/udp_out/targets", json::array({"256.1.1.1:80"}), "\"256.1.1.1\" is not a valid IPv4 address"},
           {"/udp_out/targets", json::array({"-bad-:80"}), "\"-bad-\" is not a valid host name"},
           {"/udp_out/targets", json::array({"a b:80"}), "\"a b\" is not a valid host name"},
           {"/udp_out/targets", json::array({"[::1:80"}), "unclosed '['"},
           {"/udp_out/targets", json::array({"[1.2.3.4]:80"}), "\"1.2.3.4\" is not a valid IPv6 address"},
           {"/udp_out/targets", json::array({":80"}), "the host is empty"},
           {"/udp_out/targets", json::array({"a:1", "a:1"}), "udp_out.targets[1] = \"a:1\": listed twice"},
           {"/udp_in/bind", "127.0.0.1", "udp_in.bind = \"127.0.0.1\": no port"},
           {"/udp_in/bind", "127.0.0.1:007", "the port \"007\" has a leading zero"},
           {"/vmc/target", "127.0.0.1:0", "vmc.target = \"127.0.0.1:0\": the port must be 1-65535"},
           {"/greta/asap/connect", "", "greta.asap.connect = \"\": empty; expected host:port"},
           {"/greta/zmq/endpoint", "127.0.0.1:5000", "greta.zmq.endpoint = \"127.0.0.1:5000\": must start with tcp://"},
           {"/greta/zmq/endpoint", "ipc:///tmp/greta", "greta.zmq.endpoint = \"ipc:///tmp/greta\": must start with tcp://"},
           {"/greta/zmq/endpoint", "tcp://*:0", "greta.zmq.endpoint = \"tcp://*:0\": the port must be 1-65535"},
           {"/greta/zmq/endpoint", "tcp://127.0.0.1", "greta.zmq.endpoint = \"tcp://127.0.0.1\": no port"},
           {"/http/bind", "[::1]", "http.bind = \"[::1]\": write an IPv6 address without brackets here"},
           {"/http/bind", "999.1.1.1", "http.bind = \"999.1.1.1\": \"999.1.1.1\" is not a valid IPv4 address"},
           {"/http/bind", "", "http.bind = \"\": the host is empty"},
           // The listener binds an address: a host name passed here used to fail only at start-up.
           {"/http/bind", "localhost", "http.bind = \"localhost\": \"localhost\" is a host name: a listener binds an IP address"},
           {"/udp_in/bind", "localhost:8767", "udp_in.bind = \"localhost:8767\": \"localhost\" is a host name"},
           {"/ws/allowed_origins", json::array({"https://example.com/"}), "ws.allowed_origins[0] = \"https://example.com/\": no path or trailing '/' allowed"},
           {"/ws/allowed_origins", json::array({"ftp://example.com"}), "ws.allowed_origins[0] = \"ftp://example.com\": the scheme must be http:// or https://"},
           {"/ws/allowed_origins", json::array({"example.com"}), "the scheme must be http:// or https://"},
           {"/ws/allowed_origins", json::array({"https://x.y:99999"}), "the port 99999 must be 1-65535"},
       }) {
    const std::string e = parse_error(with(c.pointer, c.value));
    EXPECT_EQ(e.rfind("behaved.json: ", 0), 0u) << e;
    EXPECT_CONTAINS(e, c.expected);
  }
}

TEST(DaemonConfigErrors, BadEnumsAndStreamIds) {
  EXPECT_EQ(parse_error(with("/inference/stochastic", "dropuot")),
            "behaved.json: inference.stochastic = \"dropuot\": must be one of \"none\", \"dropout\", \"noise\"; did you mean \"dropout\"?");
  EXPECT_EQ(parse_error(with("/log/level", "verbose")),
            "behaved.json: log.level = \"verbose\": must be one of \"trace\", \"debug\", \"info\", \"warn\", \"error\"");
  EXPECT_CONTAINS(parse_error(with("/source/mode", "microphone")), "source.mode = \"microphone\": must be one of \"auto\", \"mic\", \"file\", \"none\"");
  EXPECT_CONTAINS(parse_error(with("/smoothing/head/filter", "butterworth")), "smoothing.head.filter = \"butterworth\": must be one of");
  EXPECT_CONTAINS(parse_error(with("/vmc/eyes", "Bones")), "vmc.eyes = \"Bones\": must be one of \"bones\", \"blendshapes\", \"both\"; did you mean \"bones\"?");
  EXPECT_CONTAINS(parse_error(with("/log/target", "syslog")), "log.target = \"syslog\": must be one of \"stderr\", \"journal\"");
  const std::string id_rule = ": must be \"auto\" or a stream id of 1-32 characters A-Z a-z 0-9 _ . -";
  EXPECT_EQ(parse_error(with("/outputs/source", "my stream")), "behaved.json: outputs.source = \"my stream\"" + id_rule);
  EXPECT_EQ(parse_error(with("/outputs/source", "")), "behaved.json: outputs.source = \"\"" + id_rule);
  EXPECT_CONTAINS(parse_error(with("/outputs/source", std::string(33, 'a'))), id_rule);
  EXPECT_CONTAINS(parse_error(with("/outputs/source", "tts/1")), id_rule);
}

TEST(DaemonConfigErrors, TokenRules) {
  TempDir tmp;
  json both = with("/http/token", "abc");
  both["http"]["token_file"] = tmp.write("t", "abc\n");
  EXPECT_EQ(parse_error(both), "behaved.json: http.token and http.token_file are both set: use one of them");

  const std::string missing = (tmp.dir / "no-such-token").string();
  EXPECT_EQ(parse_error(with("/http/token_file", missing)),
            "behaved.json: http.token_file = \"" + missing + "\": cannot be read (No such file or directory)");
  EXPECT_EQ(parse_error(with("/http/token_file", tmp.dir.string())),
            "behaved.json: http.token_file = " + json(tmp.dir.string()).dump() + ": is a directory, not a file");
  const std::string fifo = (tmp.dir / "fifo").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(parse_error(with("/http/token_file", fifo)), "behaved.json: http.token_file = \"" + fifo + "\": is not a regular file");
  const std::string empty = tmp.write("empty", "\n\n");
  EXPECT_CONTAINS(parse_error(with("/http/token_file", empty)), "http.token_file = \"" + empty + "\": is empty");
  const std::string bad = tmp.write("bad", "two words\n");
  const std::string e = parse_error(with("/http/token_file", bad));
  EXPECT_CONTAINS(e, "http.token_file = \"" + bad + "\": the token in the file (not shown) must be");
  EXPECT_EQ(e.find("two words"), std::string::npos) << "the secret leaked: " << e;

  const std::string te = parse_error(with("/http/token", "p@ss word"));
  EXPECT_CONTAINS(te, "behaved.json: http.token (value not shown): must be 1-1024 token characters");
  EXPECT_EQ(te.find("p@ss"), std::string::npos) << te;
  EXPECT_CONTAINS(parse_error(with("/http/token", 12345)), "http.token (value not shown): must be a string");

  const std::string good = tmp.write("good", "  \n");  // leading whitespace only: empty token
  EXPECT_CONTAINS(parse_error(with("/http/token_file", good)), "is empty");
  const std::string ok = tmp.write("ok", "tok==\r\n");
  EXPECT_EQ(parse_config(with("/http/token_file", ok), kSrc).http.token, "tok==");
}

TEST(DaemonConfigErrors, CrossFieldChecks) {
  EXPECT_EQ(parse_error(with("/ws/max_ingest", 20)),
            "behaved.json: ws.max_ingest = 20: must not exceed ws.max_clients = 16 (each ingest stream is a WebSocket connection)");
  EXPECT_EQ(parse_error(with("/ws/dead_after_s", 10)), "behaved.json: ws.dead_after_s = 10: must be above ws.ping_interval_s = 10");
  EXPECT_EQ(parse_error(with("/udp_out", {{"enabled", true}, {"targets", json::array()}})),
            "behaved.json: udp_out.targets = []: udp_out.enabled = true needs at least one target");
  EXPECT_EQ(parse_error(with("/csv_out/greta25", true)),
            "behaved.json: csv_out.greta25 = true: needs csv_out.dir (the directory to write to; it is empty)");
  EXPECT_CONTAINS(parse_error(with("/csv_out/openface", true)), "csv_out.openface = true: needs csv_out.dir");
  EXPECT_EQ(parse_error(with("/source/mode", "file")), "behaved.json: source.mode = \"file\": needs source.file.path (it is empty)");
  json mic = with("/source/mode", "mic");
  mic["source"]["mic"]["enabled"] = false;
  EXPECT_EQ(parse_error(mic), "behaved.json: source.mode = \"mic\": needs source.mic.enabled = true");
  EXPECT_CONTAINS(parse_error(with("/source/file/paced", false)),
                  "behaved.json: source.file.paced = false with source.file.loop = true: an unpaced file would loop forever");
  EXPECT_CONTAINS(parse_error(with("/source/file/path", "/no/such/file.wav")),
                  "behaved.json: source.file.path = \"/no/such/file.wav\": cannot be read (No such file or directory)");
  EXPECT_EQ(parse_error(with("/inference/lookahead_ms", 3800)),
            "behaved.json: inference.lookahead_ms = 3800 (114 frames) with inference.hop_frames = 9: look-ahead + hop must be "
            "at most the 120-frame window, i.e. lookahead_ms <= 3700");
  EXPECT_EQ(parse_error(with("/source/mic/reopen_backoff_max_s", 0.2)),
            "behaved.json: source.mic.reopen_backoff_max_s = 0.2: must be at least source.mic.reopen_backoff_s = 0.25");
  EXPECT_EQ(parse_error(with("/udp_in/jitter_ms", 1000, with("/udp_in/max_gap_s", 1.0))),
            "behaved.json: udp_in.max_gap_s = 1: must be longer than udp_in.jitter_ms = 1000 ms");
  json sg = with("/smoothing/head", {{"filter", "sg_causal"}, {"window", 7}, {"order", 7}});
  EXPECT_EQ(parse_error(sg), "behaved.json: smoothing.head.order = 7: must be below smoothing.head.window = 7");
  sg["smoothing"]["head"]["order"] = 2;
  sg["smoothing"]["head"]["delay_frames"] = 4;
  EXPECT_EQ(parse_error(sg),
            "behaved.json: smoothing.head.delay_frames = 4: must be 0-3 ((window - 1) / 2 with smoothing.head.window = 7)");
  // Unused sg_causal parameters of another filter are not cross-checked.
  EXPECT_EQ(parse_error(with("/smoothing/head", {{"filter", "butter2"}, {"window", 7}, {"order", 7}})), "");
  EXPECT_EQ(parse_error(with("/greta/zmq/endpoint", "tcp://*:8765")),
            "behaved.json: greta.zmq.endpoint = \"tcp://*:8765\": TCP port 8765 is also http.port on http.bind = \"127.0.0.1\"");
  EXPECT_CONTAINS(parse_error(with("/greta/zmq/endpoint", "tcp://127.0.0.1:8765")), "is also http.port");
  // A host name passed --check-config and then failed to bind ("No such device"): refused here.
  EXPECT_CONTAINS(parse_error(with("/greta/zmq/endpoint", "tcp://localhost:5000")),
                  "\"localhost\" is a host name: the PUB binds an IP address");
  EXPECT_EQ(parse_error(with("/greta/zmq/endpoint", "tcp://[::1]:8765")), "");  // another address family
  json loop = with("/udp_in/enabled", true);
  loop["udp_out"] = {{"enabled", true}, {"targets", {"127.0.0.1:8767"}}};
  EXPECT_CONTAINS(parse_error(loop), "udp_out.targets[0] = \"127.0.0.1:8767\": is udp_in.bind");
  EXPECT_EQ(parse_error(with("/vmc/au_map/AU12", json::array({{{"shape", "smile"}}, {{"shape", "Smile"}}}))),
            "behaved.json: vmc.au_map.AU12[1].shape = \"Smile\": listed twice for AU12 (names match case-insensitively)");
  EXPECT_CONTAINS(parse_error(with("/vmc/au_map/AU12", json::array({{{"shape", "mouth smile"}}}))),
                  "vmc.au_map.AU12[0].shape = \"mouth smile\": a blend shape name must be printable ASCII without spaces");
  EXPECT_CONTAINS(parse_error(with("/model", "")), "behaved.json: model = \"\": must not be empty");
  EXPECT_CONTAINS(parse_error(with("/source/mic/device", "a\nb")), "source.mic.device = \"a\\nb\": must not contain control characters");
}

TEST(DaemonConfigErrors, MalformedFilesGiveTheirPosition) {
  TempDir tmp;
  const std::string bad = tmp.write("behaved.json", "{\n  \"http\": {\"port\": 1,}\n}\n");
  const std::string e = error_of([&] { load_config(bad); });
  EXPECT_EQ(e.rfind(bad + ":2:", 0), 0u) << e;
  EXPECT_CONTAINS(e, "invalid JSON");

  const std::string dup = tmp.write("dup.json", R"({"http": {"port": 1, "port": 2}})");
  EXPECT_EQ(error_of([&] { load_config(dup); }), dup + ": http.port: duplicate key (each key may appear once in an object)");
  const std::string dup2 = tmp.write("dup2.json", R"({"vmc": {"au_map": {"AU01": [{"shape": "a", "shape": "b"}]}}})");
  EXPECT_CONTAINS(error_of([&] { load_config(dup2); }), dup2 + ": vmc.au_map.AU01[0].shape: duplicate key");

  const std::string big = tmp.write("big.json", R"({"ws": {"ping_interval_s": 1e400}})");
  EXPECT_CONTAINS(error_of([&] { load_config(big); }), big + ": invalid JSON: number overflow");

  const std::string empty = tmp.write("empty.json", "");
  EXPECT_EQ(error_of([&] { load_config(empty); }),
            empty + ": the file is empty; expected a JSON object (`behaved --print-default-config` prints one)");
  const std::string blank = tmp.write("blank.json", " \n\t\n");
  EXPECT_CONTAINS(error_of([&] { load_config(blank); }), blank + ": the file is empty");

  const std::string arr = tmp.write("array.json", "[1, 2]");
  EXPECT_EQ(error_of([&] { load_config(arr); }), arr + ": the configuration = [1,2]: must be a JSON object ({...})");
  EXPECT_CONTAINS(error_of([&] { load_config(tmp.write("null.json", "null")); }), ": must be a JSON object");
  EXPECT_CONTAINS(error_of([&] { load_config(tmp.write("str.json", "\"x\"")); }), ": must be a JSON object");

  const std::string none = (tmp.dir / "missing.json").string();
  EXPECT_EQ(error_of([&] { load_config(none); }), none + ": cannot be read (No such file or directory)");
  EXPECT_CONTAINS(error_of([&] { load_config(tmp.dir.string()); }), ": is a directory");

  const std::string trailing = tmp.write("trailing.json", "{} {}");
  EXPECT_CONTAINS(error_of([&] { load_config(trailing); }), trailing + ":1:");
}

// ---- addresses, suggestions ------------------------------------------------------------------------

TEST(DaemonConfigAddresses, HostsAndEndpoints) {
  for (const char* ok : {"127.0.0.1:1", "[::1]:65535", "localhost:8766", "a-b.example.org:80", "0.0.0.0:53", "[::ffff:1.2.3.4]:9"})
    EXPECT_EQ(check_host_port(ok, false), "") << ok;
  EXPECT_EQ(check_host_port("127.0.0.1:0", true), "");
  EXPECT_NE(check_host_port("127.0.0.1:0", false), "");
  for (const char* bad : {"", "x", "1.2.3:80", "01.2.3.4:80", "h:+80", "h:-1", "h: 80", "h:80 ", "[]:80", "[::1]80",
                          "a..b:80", "_x:80", "[fe80::1%eth0]:80", "ex ample:1"})
    EXPECT_NE(check_host_port(bad, true), "") << bad;
  EXPECT_EQ(check_host(std::string(63, 'a') + ".b"), "");
  EXPECT_NE(check_host(std::string(64, 'a')), "");
  EXPECT_EQ(check_zmq_tcp_endpoint("tcp://*:5000"), "");
  EXPECT_NE(check_zmq_tcp_endpoint("tcp://*:*"), "");
  EXPECT_NE(check_zmq_tcp_endpoint("tcp://"), "");
  EXPECT_EQ(check_zmq_tcp_endpoint("tcp://127.0.0.1:*"), "");
  EXPECT_EQ(check_zmq_tcp_endpoint("tcp://[::1]:5000"), "");
  EXPECT_NE(check_zmq_tcp_endpoint("tcp://localhost:5000"), "");
  EXPECT_NE(check_zmq_tcp_endpoint("tcp://localhost:*"), "");
  const HostPort hp = split_host_port("[::1]:8766");
  EXPECT_EQ(hp.host, "::1");
  EXPECT_EQ(hp.port, 8766);
  EXPECT_THROW(split_host_port("nope"), std::invalid_argument);
  EXPECT_TRUE(is_loopback_host("127.0.0.1"));
  EXPECT_TRUE(is_loopback_host("127.5.6.7"));
  EXPECT_TRUE(is_loopback_host("::1"));
  EXPECT_TRUE(is_loopback_host("[::1]"));
  EXPECT_TRUE(is_loopback_host("LocalHost"));
  EXPECT_TRUE(is_loopback_host("::ffff:127.0.0.1"));
  EXPECT_FALSE(is_loopback_host("0.0.0.0"));
  EXPECT_FALSE(is_loopback_host("::"));
  EXPECT_FALSE(is_loopback_host("*"));
  EXPECT_FALSE(is_loopback_host("192.168.0.1"));
  EXPECT_FALSE(is_loopback_host("example.com"));
}

TEST(DaemonConfigAddresses, Suggestions) {
  EXPECT_EQ(closest_match("prot", {"bind", "port"}), "port");
  EXPECT_EQ(closest_match("PORT", {"bind", "port"}), "port");
  EXPECT_EQ(closest_match("max_client", {"max_clients", "max_ingest"}), "max_clients");
  EXPECT_EQ(closest_match("xyz", {"bind", "port"}), "");
  EXPECT_EQ(closest_match("a", {"b"}), "");
  EXPECT_EQ(closest_match("anything", {}), "");
}

TEST(DaemonConfigBinds, DescribesListenersAndFlagsExposure) {
  const std::string d = describe_binds(DaemonConfig{});
  EXPECT_CONTAINS(d, "HTTP/WebSocket  listen tcp 127.0.0.1:8765");
  EXPECT_CONTAINS(d, "no token");
  EXPECT_CONTAINS(d, "Greta ZeroMQ    bind PUB tcp://127.0.0.1:5000");
  EXPECT_CONTAINS(d, "UDP audio in    off");
  EXPECT_CONTAINS(d, "UDP frames out  off");
  EXPECT_CONTAINS(d, "VMC out         off");
  EXPECT_CONTAINS(d, "models/samples/libri_sense_and_sensibility.wav (looped)");
  EXPECT_EQ(d.find("NOT loopback"), std::string::npos);

  json j = with("/http/bind", "0.0.0.0");
  j["http"]["token"] = "secret-token";
  j["udp_in"] = {{"enabled", true}, {"bind", "[::]:8767"}};
  j["greta"]["zmq"]["endpoint"] = "tcp://*:5000";
  j["udp_out"] = {{"enabled", true}, {"targets", {"10.0.0.2:8766", "10.0.0.3:8766"}}};
  j["vmc"]["enabled"] = true;
  j["csv_out"] = {{"dir", "rec"}, {"openface", true}};
  j["http"]["port"] = 0;
  const std::string e = describe_binds(parse_config(j, kSrc));
  EXPECT_CONTAINS(e, "listen tcp 0.0.0.0:0 (ephemeral port)");
  EXPECT_CONTAINS(e, "token from http.token");
  EXPECT_EQ(e.find("secret-token"), std::string::npos);
  EXPECT_CONTAINS(e, "listen udp [::]:8767");
  EXPECT_CONTAINS(e, "send to 10.0.0.2:8766, 10.0.0.3:8766");
  EXPECT_CONTAINS(e, "send OSC to 127.0.0.1:39539");
  EXPECT_CONTAINS(e, "write openface to rec");
  std::size_t n = 0;
  for (std::size_t p = e.find("NOT loopback"); p != std::string::npos; p = e.find("NOT loopback", p + 1)) ++n;
  EXPECT_EQ(n, 3u) << e;  // HTTP, ZeroMQ, UDP in
}

// ---- robustness -------------------------------------------------------------------------------------

TEST(DaemonConfigFuzz, RandomMutationsNeverCrash) {
  std::mt19937 rng(20240611);
  const json base = to_json(DaemonConfig{});
  const std::vector<json> values{nullptr,
                                 true,
                                 false,
                                 0,
                                 -1,
                                 1,
                                 2,
                                 2147483648LL,
                                 std::numeric_limits<std::int64_t>::min(),
                                 std::numeric_limits<std::uint64_t>::max(),
                                 0.5,
                                 -0.0,
                                 1e300,
                                 -1e-300,
                                 "",
                                 "x",
                                 "auto",
                                 "none",
                                 "tcp://*:0",
                                 "[::1]:1",
                                 "127.0.0.1:8765",
                                 std::string(5000, 'a'),
                                 "\xc3\xa9t\xc3\xa9",
                                 json::array(),
                                 json::array({1, "a", nullptr}),
                                 json::array({0.1, 0.2, 0.3}),
                                 json::object(),
                                 json::object({{"shape", "x"}, {"gain", 2}}),
                                 json::object({{"a", 1}})};
  auto pick = [&](std::size_t n) { return std::uniform_int_distribution<std::size_t>(0, n - 1)(rng); };
  int parsed = 0, rejected = 0;
  for (int iter = 0; iter < 200; ++iter) {
    json doc = base;
    const int mutations = 1 + static_cast<int>(pick(3));
    for (int m = 0; m < mutations; ++m) {
      // Every node (objects included) by JSON pointer.
      std::vector<std::string> nodes;
      std::function<void(const json&, const std::string&)> walk = [&](const json& j, const std::string& at) {
        nodes.push_back(at);
        if (j.is_object())
          for (auto it = j.begin(); it != j.end(); ++it) walk(*it, at + "/" + it.key());
        else if (j.is_array())
          for (std::size_t i = 0; i < j.size(); ++i) walk(j[i], at + "/" + std::to_string(i));
      };
      walk(doc, "");
      const std::string at = nodes[pick(nodes.size())];
      const json::json_pointer ptr(at);
      switch (pick(5)) {
        case 0:  // replace with an arbitrary value
          if (at.empty()) doc = values[pick(values.size())];
          else doc[ptr] = values[pick(values.size())];
          break;
        case 1:  // remove
          if (!at.empty()) {
            json& parent = doc[ptr.parent_pointer()];
            if (parent.is_object()) parent.erase(ptr.back());
            else if (parent.is_array() && !parent.empty()) parent.erase(parent.begin());
          }
          break;
        case 2:  // add a key
          if (doc[ptr].is_object()) doc[ptr]["unexpected_" + std::to_string(pick(3))] = values[pick(values.size())];
          break;
        case 3: {  // perturb a string or a number
          json& v = doc[ptr];
          if (v.is_string()) {
            std::string s = v.get<std::string>();
            if (!s.empty()) s[pick(s.size())] = static_cast<char>(" :[]*.0a9/-"[pick(11)]);
            else s = "?";
            v = s;
          } else if (v.is_number()) {
            const double factors[] = {-1.0, 0.0, 0.5, 2.0, 1000.0, 1e9};
            v = v.get<double>() * factors[pick(6)];
          } else if (v.is_boolean()) {
            v = !v.get<bool>();
          }
          break;
        }
        case 4:  // rename a key (a typo)
          if (!at.empty()) {
            json& parent = doc[ptr.parent_pointer()];
            if (parent.is_object()) {
              json moved = parent[ptr.back()];
              parent.erase(ptr.back());
              parent[ptr.back() + "s"] = std::move(moved);
            }
          }
          break;
      }
    }
    try {
      const DaemonConfig c = parse_config(doc, kSrc);
      ++parsed;
      EXPECT_EQ(parse_config(to_json(c), kSrc), c) << doc.dump();
      (void)describe_binds(c);
    } catch (const ConfigError& e) {
      ++rejected;
      const std::string what = e.what();
      EXPECT_EQ(what.rfind("behaved.json: ", 0), 0u) << what;
      EXPECT_GT(what.size(), std::string("behaved.json: ").size());
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not a ConfigError: " << e.what() << "\n" << doc.dump();
    }
    // The text form goes through the JSON parser too.
    try {
      (void)parse_config(parse_json(doc.dump(), kSrc), kSrc);
    } catch (const ConfigError&) {
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not a ConfigError: " << e.what();
    }
  }
  EXPECT_GT(parsed, 0);
  EXPECT_GT(rejected, 0);
}
