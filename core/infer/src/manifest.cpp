#include "behave/core/manifest.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "behave/core/channels.hpp"
#include "behave/core/hash.hpp"
#include "behave/core/json_reader.hpp"
#include "behave/features/extractor.hpp"

namespace behave::core {

namespace fs = std::filesystem;

std::string architecture_name(ModelKind k) {
  switch (k) {
    case ModelKind::aed: return "aed_unet1d";
    case ModelKind::ed: return "ed_unet1d";
    case ModelKind::cgan: return "cgan_conv";
  }
  return "?";
}

std::string model_kind_name(ModelKind k) {
  switch (k) {
    case ModelKind::aed: return "aed";
    case ModelKind::ed: return "ed";
    case ModelKind::cgan: return "cgan";
  }
  return "?";
}

namespace {

// NaN and ±Inf are not JSON; nlohmann writes them as null. Ranges are checked before writing.
nlohmann::json channel_json(const ChannelInfo& c, bool output) {
  nlohmann::json j = {{"name", c.name}, {"min", c.min}, {"max", c.max}};
  if (output) {
    j["group"] = c.group;
    j["unit"] = c.unit;
  }
  return j;
}

}  // namespace

nlohmann::json Manifest::to_json() const {
  const Architecture& a = architecture;
  nlohmann::json arch = {{"name", architecture_name(a.kind)},
                         {"kernel", a.kernel},
                         {"dropout", a.dropout},
                         {"base_width", a.base_width},
                         {"encoder_channels", nlohmann::json::array()},
                         {"groups", {{"gaze", a.gaze}, {"head", a.head}, {"au", a.au}}},
                         {"upsampling", a.upsampling},
                         {"disc_head", a.disc_head},
                         {"noise_size", a.noise_size},
                         {"hidden_size", a.hidden_size}};
  if (a.kind != ModelKind::cgan)
    for (int m : {1, 2, 4, 8, 8}) arch["encoder_channels"].push_back(a.base_width * m);
  nlohmann::json in = nlohmann::json::array(), out = nlohmann::json::array();
  for (const auto& c : inputs) in.push_back(channel_json(c, false));
  for (const auto& c : outputs) out.push_back(channel_json(c, true));
  return {{"format_version", std::to_string(format_major) + "." + std::to_string(format_minor)},
          {"name", name},
          {"architecture", arch},
          {"window_frames", window_frames},
          {"fps", fps},
          {"train_hop_frames", train_hop_frames},
          {"inputs", in},
          {"outputs", out},
          {"feature_extractor",
           {{"name", feature_extractor.name},
            {"version", feature_extractor.version},
            {"rate_hz", feature_extractor.rate_hz},
            {"delta", {{"method", feature_extractor.delta_method}, {"W", feature_extractor.delta_w}}},
            {"silence_features", feature_extractor.silence_features}}},
          {"training", training},
          {"weights", {{"file", weights.file}, {"sha256", weights.sha256}, {"parameter_count", weights.parameter_count}}},
          {"created", created},
          {"git_revision", git_revision},
          {"git_dirty", git_dirty},
          {"libtorch_version", libtorch_version}};
}

Manifest new_manifest(const Architecture& a) {
  Manifest m;
  m.architecture = a;
  m.window_frames = a.window_frames;
  for (const auto& n : features::feature_names()) m.inputs.push_back({n, "", "", 0.0, 1.0});
  for (const auto& c : output_channels())
    m.outputs.push_back({std::string(c.name), std::string(group_name(c.group)), std::string(c.unit), 0.0, 1.0});
  m.feature_extractor.name = std::string(features::kExtractorName);
  m.feature_extractor.version = std::string(features::kExtractorVersion);
  m.feature_extractor.rate_hz = features::kSampleRateHz;
  const auto s = features::silence_features();
  m.feature_extractor.silence_features.assign(s.begin(), s.end());
  return m;
}

namespace {
Manifest parse_manifest(const nlohmann::json& j, const std::string& file, std::vector<std::string>* warnings);
}  // namespace

Manifest read_manifest(const std::string& dir, std::vector<std::string>* warnings) {
  const std::string file = (fs::path(dir) / "manifest.json").string();
  if (!fs::is_directory(dir)) throw BundleError(dir + ": not a bundle directory (no such directory)");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw BundleError(file + ": missing or unreadable");
  std::ostringstream text;
  text << in.rdbuf();
  return parse_manifest_text(text.str(), file, warnings);
}

Manifest parse_manifest_text(const std::string& text, const std::string& file, std::vector<std::string>* warnings) {
  try {
    return parse_manifest(parse_json(text, file), file, warnings);
  } catch (const JsonError& e) {
    const std::string what = e.what();
    throw BundleError(what.rfind(file, 0) == 0 ? what : file + ": " + what);
  }
}

SelfTest parse_selftest(const std::string& text, const std::string& file, int window_frames) {
  nlohmann::json st;
  try {
    st = parse_json(text, file);
  } catch (const JsonError& e) {
    throw BundleError(e.what());
  }
  if (!st.is_object() || !st.contains("output") || !st["output"].is_array() || !st.contains("frames") ||
      !st["frames"].is_number_integer())
    throw BundleError(file + ": needs \"frames\" and an \"output\" array");
  const auto& frames = st["frames"];
  if (frames.is_number_unsigned() ? frames.get<std::uint64_t>() != static_cast<std::uint64_t>(window_frames)
                                  : frames.get<std::int64_t>() != window_frames)
    throw BundleError(file + ": frames = " + frames.dump() + " but window_frames = " + std::to_string(window_frames));
  const auto& expect = st["output"];
  const std::size_t n = static_cast<std::size_t>(kNumOutputs) * static_cast<std::size_t>(window_frames);
  if (expect.size() != n)
    throw BundleError(file + ": output has " + std::to_string(expect.size()) + " values; expected " + std::to_string(n));
  SelfTest out;
  out.frames = window_frames;
  out.output.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!expect[i].is_number()) throw BundleError(file + ": output[" + std::to_string(i) + "] is not a number");
    out.output.push_back(expect[i].get<double>());
  }
  return out;
}

namespace {

Manifest parse_manifest(const nlohmann::json& j, const std::string& file, std::vector<std::string>* warnings) {
  ObjectReader r(j, "");
  Manifest m;

  const std::string ver = r.string_at("format_version");
  int major = 0, minor = 0;
  if (std::sscanf(ver.c_str(), "%d.%d", &major, &minor) != 2)
    r.fail("format_version \"" + ver + "\" is not MAJOR.MINOR");
  if (major != kBundleFormatMajor)
    r.fail("format_version " + ver + " is not supported (this build reads " + std::to_string(kBundleFormatMajor) + ".x)");
  if (minor > kBundleFormatMinor && warnings)
    warnings->push_back(file + ": format_version " + ver + " is newer than this build's " +
                        std::to_string(kBundleFormatMajor) + "." + std::to_string(kBundleFormatMinor) +
                        "; unknown fields are ignored");
  m.format_major = major;
  m.format_minor = minor;
  if (r.has("name")) m.name = r.string_at("name");

  ObjectReader a = r.child_at("architecture");
  const std::string an = a.string_at("name");
  Architecture& arch = m.architecture;
  if (an == "aed_unet1d") arch.kind = ModelKind::aed;
  else if (an == "ed_unet1d") arch.kind = ModelKind::ed;
  else if (an == "cgan_conv") arch.kind = ModelKind::cgan;
  else r.fail("architecture.name \"" + an + "\" is unknown (known: aed_unet1d, ed_unet1d, cgan_conv)");
  arch.kernel = static_cast<int>(a.integer_at("kernel"));
  if (arch.kernel != 3) r.fail("architecture.kernel = " + std::to_string(arch.kernel) + ": only 3 is supported");
  arch.dropout = a.number_at("dropout");
  if (arch.dropout < 0.0 || arch.dropout >= 1.0) r.fail("architecture.dropout must be in [0, 1)");
  arch.base_width = static_cast<int>(a.integer_at("base_width"));
  if (arch.base_width < 1 || arch.base_width > 1024) r.fail("architecture.base_width must be 1-1024");
  ObjectReader g = a.child_at("groups");
  arch.gaze = static_cast<int>(g.integer_at("gaze"));
  arch.head = static_cast<int>(g.integer_at("head"));
  arch.au = static_cast<int>(g.integer_at("au"));
  if (arch.gaze != 8 || arch.head != 3 || arch.au != 17)
    r.fail("architecture.groups = " + j["architecture"]["groups"].dump() + ": must be gaze 8, head 3, au 17");
  arch.upsampling = a.string_at("upsampling");
  if (arch.upsampling != "linear_align_corners")
    r.fail("architecture.upsampling \"" + arch.upsampling + "\" is unknown (known: linear_align_corners)");
  arch.disc_head = a.string_at("disc_head");
  if (arch.disc_head != "patch" && arch.disc_head != "time_linear" && arch.disc_head != "pool")
    r.fail("architecture.disc_head \"" + arch.disc_head + "\" is unknown (known: patch, time_linear, pool)");
  arch.noise_size = static_cast<int>(a.integer_at("noise_size"));
  arch.hidden_size = static_cast<int>(a.integer_at("hidden_size"));
  if (arch.noise_size < 0 || arch.noise_size > 1024) r.fail("architecture.noise_size must be 0-1024");
  if (arch.hidden_size < 1 || arch.hidden_size > 4096) r.fail("architecture.hidden_size must be 1-4096");

  m.window_frames = static_cast<int>(r.integer_at("window_frames"));
  m.fps = static_cast<int>(r.integer_at("fps"));
  m.train_hop_frames = static_cast<int>(r.integer_at("train_hop_frames"));
  if (m.fps != features::kFps) r.fail("fps = " + std::to_string(m.fps) + ": this build runs at " + std::to_string(features::kFps));
  if (m.window_frames < 16 || m.window_frames > 3600) r.fail("window_frames = " + std::to_string(m.window_frames) + ": must be 16-3600");
  if (m.train_hop_frames < 1 || m.train_hop_frames > m.window_frames)
    r.fail("train_hop_frames = " + std::to_string(m.train_hop_frames) + ": must be 1-window_frames (" +
           std::to_string(m.window_frames) + ")");
  arch.window_frames = m.window_frames;

  auto read_channels = [&](const std::string& key, bool output, std::size_t expect) {
    const auto& arr = r.array_at(key);
    if (arr.size() != expect)
      r.fail(key + " has " + std::to_string(arr.size()) + " entries; expected " + std::to_string(expect));
    std::vector<ChannelInfo> out;
    for (std::size_t i = 0; i < arr.size(); ++i) {
      ObjectReader c(arr[i], key + "[" + std::to_string(i) + "]");
      ChannelInfo ci;
      ci.name = c.string_at("name");
      ci.min = c.number_at("min");
      ci.max = c.number_at("max");
      if (ci.max < ci.min) c.fail(c.path_of("max") + " = " + std::to_string(ci.max) + " is below min = " + std::to_string(ci.min));
      if (output) {
        ci.group = c.string_at("group");
        ci.unit = c.string_at("unit");
      }
      out.push_back(ci);
    }
    return out;
  };
  m.inputs = read_channels("inputs", false, features::kNumFeatures);
  m.outputs = read_channels("outputs", true, kNumOutputs);
  const auto& names = features::feature_names();
  for (std::size_t i = 0; i < names.size(); ++i)
    if (m.inputs[i].name != names[i])
      r.fail("inputs[" + std::to_string(i) + "].name is \"" + m.inputs[i].name + "\"; the running extractor's is \"" +
             names[i] + "\"");
  const auto& ch = output_channels();
  for (std::size_t i = 0; i < ch.size(); ++i) {
    if (m.outputs[i].name != ch[i].name)
      r.fail("outputs[" + std::to_string(i) + "].name is \"" + m.outputs[i].name + "\"; expected \"" +
             std::string(ch[i].name) + "\"");
    if (m.outputs[i].group != group_name(ch[i].group))
      r.fail("outputs[" + std::to_string(i) + "].group is \"" + m.outputs[i].group + "\"; expected \"" +
             std::string(group_name(ch[i].group)) + "\"");
  }

  ObjectReader fx = r.child_at("feature_extractor");
  m.feature_extractor.name = fx.string_at("name");
  m.feature_extractor.version = fx.string_at("version");
  m.feature_extractor.rate_hz = static_cast<int>(fx.integer_at("rate_hz"));
  if (m.feature_extractor.name != features::kExtractorName || m.feature_extractor.version != features::kExtractorVersion)
    r.fail("feature_extractor is " + m.feature_extractor.name + " " + m.feature_extractor.version +
           "; this build runs " + std::string(features::kExtractorName) + " " + std::string(features::kExtractorVersion));
  if (m.feature_extractor.rate_hz != features::kSampleRateHz)
    r.fail("feature_extractor.rate_hz = " + std::to_string(m.feature_extractor.rate_hz) + ": must be 16000");
  ObjectReader d = fx.child_at("delta");
  m.feature_extractor.delta_method = d.string_at("method");
  m.feature_extractor.delta_w = static_cast<int>(d.integer_at("W"));
  if (m.feature_extractor.delta_method != "regression" || m.feature_extractor.delta_w != 2)
    r.fail("feature_extractor.delta must be {\"method\": \"regression\", \"W\": 2}");
  const auto& sil = fx.array_at("silence_features");
  if (sil.size() != features::kNumFeatures) r.fail("feature_extractor.silence_features must have 27 values");
  for (std::size_t i = 0; i < sil.size(); ++i) {
    if (!sil[i].is_number() || !std::isfinite(sil[i].get<double>()))
      r.fail("feature_extractor.silence_features[" + std::to_string(i) + "] must be a finite number");
    m.feature_extractor.silence_features.push_back(sil[i].get<double>());
  }

  if (const nlohmann::json* t = r.get("training")) m.training = *t;
  ObjectReader w = r.child_at("weights");
  m.weights.file = w.string_at("file");
  if (m.weights.file.empty() || m.weights.file.find('/') != std::string::npos || m.weights.file == "..")
    r.fail("weights.file \"" + m.weights.file + "\" must be a plain file name inside the bundle");
  m.weights.sha256 = w.string_at("sha256");
  m.weights.parameter_count = w.integer_at("parameter_count");
  m.created = r.string_at("created");
  m.git_revision = r.string_at("git_revision");
  m.git_dirty = r.boolean_at("git_dirty");
  m.libtorch_version = r.string_at("libtorch_version");
  return m;
}

}  // namespace

void write_manifest(const std::string& dir, const Manifest& m) {
  for (const auto* list : {&m.inputs, &m.outputs})
    for (const auto& c : *list)
      if (!std::isfinite(c.min) || !std::isfinite(c.max))
        throw BundleError(dir + ": refusing to write a non-finite range for " + c.name);
  fs::create_directories(dir);
  const std::string file = (fs::path(dir) / "manifest.json").string();
  const std::string tmp = file + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) throw BundleError(file + ": cannot write");
    out << m.to_json().dump(2) << "\n";
    if (!out) throw BundleError(file + ": write failed");
  }
  fs::rename(tmp, file);
}

std::string bundle_file_sha256(const std::string& path) {
  try {
    return sha256_file(path);
  } catch (const std::runtime_error& e) {
    throw BundleError(e.what());
  }
}

}  // namespace behave::core
