#include "behave/core/manifest.hpp"

#include <openssl/evp.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "behave/core/channels.hpp"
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

// Reads typed fields of one JSON object, naming the file and the path of any problem.
class Reader {
 public:
  Reader(const nlohmann::json& j, std::string file, std::string path) : j_(j), file_(std::move(file)), path_(std::move(path)) {
    if (!j_.is_object()) fail(path_.empty() ? "the top level must be an object" : path_ + " must be an object");
  }
  [[noreturn]] void fail(const std::string& what) const { throw BundleError(file_ + ": " + what); }
  std::string at(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  const nlohmann::json& get(const std::string& key) const {
    const auto it = j_.find(key);
    if (it == j_.end()) fail(at(key) + " is missing");
    return *it;
  }
  bool has(const std::string& key) const { return j_.contains(key); }
  std::string str(const std::string& key) const {
    const auto& v = get(key);
    if (!v.is_string()) fail(at(key) + " must be a string");
    return v.get<std::string>();
  }
  std::int64_t integer(const std::string& key) const {
    const auto& v = get(key);
    if (!v.is_number_integer()) fail(at(key) + " must be an integer");
    return v.get<std::int64_t>();
  }
  double number(const std::string& key) const {
    const auto& v = get(key);
    if (v.is_null()) fail(at(key) + " is NaN (null: NaN and Inf are not JSON)");
    if (!v.is_number()) fail(at(key) + " must be a number");
    const double d = v.get<double>();
    if (std::isnan(d)) fail(at(key) + " is NaN");
    if (!std::isfinite(d)) fail(at(key) + " is infinite");
    return d;
  }
  bool boolean(const std::string& key) const {
    const auto& v = get(key);
    if (!v.is_boolean()) fail(at(key) + " must be true or false");
    return v.get<bool>();
  }
  Reader child(const std::string& key) const { return Reader(get(key), file_, at(key)); }
  const nlohmann::json& array(const std::string& key) const {
    const auto& v = get(key);
    if (!v.is_array()) fail(at(key) + " must be an array");
    return v;
  }
  const std::string& file() const { return file_; }

 private:
  const nlohmann::json& j_;
  std::string file_, path_;
};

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

Manifest read_manifest(const std::string& dir, std::vector<std::string>* warnings) {
  const std::string file = (fs::path(dir) / "manifest.json").string();
  if (!fs::is_directory(dir)) throw BundleError(dir + ": not a bundle directory (no such directory)");
  std::ifstream in(file);
  if (!in) throw BundleError(file + ": missing or unreadable");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw BundleError(file + ": invalid JSON: " + e.what());
  }
  Reader r(j, file, "");
  Manifest m;

  const std::string ver = r.str("format_version");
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
  if (r.has("name")) m.name = r.str("name");

  const Reader a = r.child("architecture");
  const std::string an = a.str("name");
  Architecture& arch = m.architecture;
  if (an == "aed_unet1d") arch.kind = ModelKind::aed;
  else if (an == "ed_unet1d") arch.kind = ModelKind::ed;
  else if (an == "cgan_conv") arch.kind = ModelKind::cgan;
  else r.fail("architecture.name \"" + an + "\" is unknown (known: aed_unet1d, ed_unet1d, cgan_conv)");
  arch.kernel = static_cast<int>(a.integer("kernel"));
  if (arch.kernel != 3) r.fail("architecture.kernel = " + std::to_string(arch.kernel) + ": only 3 is supported");
  arch.dropout = a.number("dropout");
  if (arch.dropout < 0.0 || arch.dropout >= 1.0) r.fail("architecture.dropout must be in [0, 1)");
  arch.base_width = static_cast<int>(a.integer("base_width"));
  if (arch.base_width < 1 || arch.base_width > 1024) r.fail("architecture.base_width must be 1-1024");
  const Reader g = a.child("groups");
  arch.gaze = static_cast<int>(g.integer("gaze"));
  arch.head = static_cast<int>(g.integer("head"));
  arch.au = static_cast<int>(g.integer("au"));
  if (arch.gaze != 8 || arch.head != 3 || arch.au != 17)
    r.fail("architecture.groups = " + a.get("groups").dump() + ": must be gaze 8, head 3, au 17");
  arch.upsampling = a.str("upsampling");
  if (arch.upsampling != "linear_align_corners")
    r.fail("architecture.upsampling \"" + arch.upsampling + "\" is unknown (known: linear_align_corners)");
  arch.disc_head = a.str("disc_head");
  if (arch.disc_head != "patch" && arch.disc_head != "time_linear" && arch.disc_head != "pool")
    r.fail("architecture.disc_head \"" + arch.disc_head + "\" is unknown (known: patch, time_linear, pool)");
  arch.noise_size = static_cast<int>(a.integer("noise_size"));
  arch.hidden_size = static_cast<int>(a.integer("hidden_size"));
  if (arch.noise_size < 0 || arch.noise_size > 1024) r.fail("architecture.noise_size must be 0-1024");
  if (arch.hidden_size < 1 || arch.hidden_size > 4096) r.fail("architecture.hidden_size must be 1-4096");

  m.window_frames = static_cast<int>(r.integer("window_frames"));
  m.fps = static_cast<int>(r.integer("fps"));
  m.train_hop_frames = static_cast<int>(r.integer("train_hop_frames"));
  if (m.fps != features::kFps) r.fail("fps = " + std::to_string(m.fps) + ": this build runs at " + std::to_string(features::kFps));
  if (m.window_frames < 16 || m.window_frames > 3600) r.fail("window_frames = " + std::to_string(m.window_frames) + ": must be 16-3600");
  if (m.train_hop_frames < 1 || m.train_hop_frames > m.window_frames)
    r.fail("train_hop_frames = " + std::to_string(m.train_hop_frames) + ": must be 1-window_frames (" +
           std::to_string(m.window_frames) + ")");
  arch.window_frames = m.window_frames;

  auto read_channels = [&](const std::string& key, bool output, std::size_t expect) {
    const auto& arr = r.array(key);
    if (arr.size() != expect)
      r.fail(key + " has " + std::to_string(arr.size()) + " entries; expected " + std::to_string(expect));
    std::vector<ChannelInfo> out;
    for (std::size_t i = 0; i < arr.size(); ++i) {
      const Reader c(arr[i], file, key + "[" + std::to_string(i) + "]");
      ChannelInfo ci;
      ci.name = c.str("name");
      ci.min = c.number("min");
      ci.max = c.number("max");
      if (ci.max < ci.min) c.fail(c.at("max") + " = " + std::to_string(ci.max) + " is below min = " + std::to_string(ci.min));
      if (output) {
        ci.group = c.str("group");
        ci.unit = c.str("unit");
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

  const Reader fx = r.child("feature_extractor");
  m.feature_extractor.name = fx.str("name");
  m.feature_extractor.version = fx.str("version");
  m.feature_extractor.rate_hz = static_cast<int>(fx.integer("rate_hz"));
  if (m.feature_extractor.name != features::kExtractorName || m.feature_extractor.version != features::kExtractorVersion)
    r.fail("feature_extractor is " + m.feature_extractor.name + " " + m.feature_extractor.version +
           "; this build runs " + std::string(features::kExtractorName) + " " + std::string(features::kExtractorVersion));
  if (m.feature_extractor.rate_hz != features::kSampleRateHz)
    r.fail("feature_extractor.rate_hz = " + std::to_string(m.feature_extractor.rate_hz) + ": must be 16000");
  const Reader d = fx.child("delta");
  m.feature_extractor.delta_method = d.str("method");
  m.feature_extractor.delta_w = static_cast<int>(d.integer("W"));
  if (m.feature_extractor.delta_method != "regression" || m.feature_extractor.delta_w != 2)
    r.fail("feature_extractor.delta must be {\"method\": \"regression\", \"W\": 2}");
  const auto& sil = fx.array("silence_features");
  if (sil.size() != features::kNumFeatures) r.fail("feature_extractor.silence_features must have 27 values");
  for (std::size_t i = 0; i < sil.size(); ++i) {
    if (!sil[i].is_number() || !std::isfinite(sil[i].get<double>()))
      r.fail("feature_extractor.silence_features[" + std::to_string(i) + "] must be a finite number");
    m.feature_extractor.silence_features.push_back(sil[i].get<double>());
  }

  if (r.has("training")) m.training = r.get("training");
  const Reader w = r.child("weights");
  m.weights.file = w.str("file");
  if (m.weights.file.empty() || m.weights.file.find('/') != std::string::npos || m.weights.file == "..")
    r.fail("weights.file \"" + m.weights.file + "\" must be a plain file name inside the bundle");
  m.weights.sha256 = w.str("sha256");
  m.weights.parameter_count = w.integer("parameter_count");
  m.created = r.str("created");
  m.git_revision = r.str("git_revision");
  m.git_dirty = r.boolean("git_dirty");
  m.libtorch_version = r.str("libtorch_version");
  return m;
}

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

std::string sha256_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BundleError(path + ": missing or unreadable");
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  char buf[65536];
  while (in) {
    in.read(buf, sizeof buf);
    if (in.gcount() > 0) EVP_DigestUpdate(ctx, buf, static_cast<std::size_t>(in.gcount()));
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx, md, &len);
  EVP_MD_CTX_free(ctx);
  std::ostringstream hex;
  for (unsigned int i = 0; i < len; ++i) {
    char b[3];
    std::snprintf(b, sizeof b, "%02x", md[i]);
    hex << b;
  }
  return hex.str();
}

}  // namespace behave::core
