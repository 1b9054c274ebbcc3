#include "http_util.hpp"

#include "behave/core/json_reader.hpp"
#include "behave/net/net_schema.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

namespace behave::net {

namespace {
std::string num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}
std::string check_range(const char* key, double v, double lo, double hi) {
  if (!(v >= lo && v <= hi))
    return std::string(key) + " = " + num(v) + ": must be " + num(lo) + "-" + num(hi);
  return {};
}
}  // namespace

std::string HttpServerOptions::validate() const {
  if (std::string e = schema_error(http_server_schema(), *this); !e.empty()) return e;
  const std::string checks[] = {
      check_range("http.handshake_timeout_s", handshake_timeout_s, 0.01, 3600),
      check_range("http.shutdown_grace_s", shutdown_grace_s, 0, 60),
  };
  for (const auto& c : checks)
    if (!c.empty()) return c;
  return {};
}

namespace detail {

namespace {
int hex(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}
char lower(char c) { return (c >= 'A' && c <= 'Z') ? char(c - 'A' + 'a') : c; }
bool iequal(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (lower(a[i]) != lower(b[i])) return false;
  return true;
}
std::string short_dump(const nlohmann::json& j) {
  std::string s = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}
// Integer value of a JSON number that is an integer (not 16000.0), else nullopt; huge unsigned
// values saturate (they fail every range check anyway).
std::optional<long long> json_int(const nlohmann::json& j) {
  if (j.is_number_unsigned()) {
    const auto u = j.get<std::uint64_t>();
    return u > static_cast<std::uint64_t>(std::numeric_limits<long long>::max()) ? std::numeric_limits<long long>::max()
                                                                                 : static_cast<long long>(u);
  }
  if (j.is_number_integer()) return j.get<long long>();
  return std::nullopt;
}
}  // namespace

bool percent_decode(std::string_view in, std::string& out) {
  out.clear();
  out.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    char c = in[i];
    if (c == '%') {
      if (i + 2 >= in.size()) return false;
      const int h = hex(in[i + 1]), l = hex(in[i + 2]);
      if (h < 0 || l < 0) return false;
      c = static_cast<char>(h * 16 + l);
      i += 2;
    }
    if (c == '\0') return false;
    out.push_back(c);
  }
  return true;
}

const std::string* Target::param(std::string_view key) const {
  for (const auto& [k, v] : query)
    if (k == key) return &v;
  return nullptr;
}

bool parse_target(std::string_view target, Target& out) {
  out = Target{};
  if (target.empty() || target.front() != '/') return false;
  const auto q = target.find('?');
  const std::string_view path = target.substr(0, q);
  if (path.find('#') != std::string_view::npos) return false;
  if (!percent_decode(path, out.path)) return false;
  if (q == std::string_view::npos) return true;
  std::string_view rest = target.substr(q + 1);
  if (const auto h = rest.find('#'); h != std::string_view::npos) rest = rest.substr(0, h);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view kv = rest.substr(0, amp);
    rest = amp == std::string_view::npos ? std::string_view{} : rest.substr(amp + 1);
    if (kv.empty()) continue;
    const auto eq = kv.find('=');
    std::string k, v;
    if (!percent_decode(kv.substr(0, eq), k)) return false;
    if (eq != std::string_view::npos && !percent_decode(kv.substr(eq + 1), v)) return false;
    out.query.emplace_back(std::move(k), std::move(v));
  }
  return true;
}

std::string reserved_stream_id(std::string_view id) {
  const auto numbered = [&](std::string_view prefix) {
    return id.size() > prefix.size() && id.substr(0, prefix.size()) == prefix &&
           std::all_of(id.begin() + static_cast<std::ptrdiff_t>(prefix.size()), id.end(),
                       [](char c) { return c >= '0' && c <= '9'; });
  };
  if (id == "auto") return "it names the subscribers' default";
  if (id == "mic") return "it names the microphone";
  if (numbered("udp-")) return "udp-<n> names UDP ingest stream n";
  if (numbered("ws-")) return "ws-<n> names the default stream of WebSocket ingest session n";
  return "";
}

bool valid_stream_id(std::string_view id) {
  if (id.empty() || id.size() > 32) return false;
  for (char c : id) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
                    c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::optional<std::string_view> bearer_token(std::string_view a) {
  while (!a.empty() && a.front() == ' ') a.remove_prefix(1);
  if (a.size() < 7 || !iequal(a.substr(0, 6), "bearer") || a[6] != ' ') return std::nullopt;
  a.remove_prefix(7);
  while (!a.empty() && a.front() == ' ') a.remove_prefix(1);
  while (!a.empty() && (a.back() == ' ' || a.back() == '\t')) a.remove_suffix(1);
  if (a.empty()) return std::nullopt;
  return a;
}

bool token_equal(std::string_view given, std::string_view expected) {
  unsigned char diff = given.size() == expected.size() ? 0 : 1;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const unsigned char g = i < given.size() ? static_cast<unsigned char>(given[i]) : 0;
    diff |= static_cast<unsigned char>(g ^ static_cast<unsigned char>(expected[i]));
  }
  return diff == 0 && !expected.empty();
}

bool origin_allowed(std::string_view origin, const std::vector<std::string>& allowed) {
  std::string_view o = origin;
  while (!o.empty() && o.back() == '/') o.remove_suffix(1);
  for (const auto& a : allowed) {
    std::string_view w = a;
    while (!w.empty() && w.back() == '/') w.remove_suffix(1);
    if (iequal(o, w)) return true;
  }
  std::string_view rest;
  if (o.size() > 7 && iequal(o.substr(0, 7), "http://")) rest = o.substr(7);
  else if (o.size() > 8 && iequal(o.substr(0, 8), "https://")) rest = o.substr(8);
  else return false;
  std::string_view host = rest, port;
  if (!rest.empty() && rest.front() == '[') {
    const auto close = rest.find(']');
    if (close == std::string_view::npos) return false;
    host = rest.substr(0, close + 1);
    port = rest.substr(close + 1);
  } else if (const auto colon = rest.find(':'); colon != std::string_view::npos) {
    host = rest.substr(0, colon);
    port = rest.substr(colon);
  }
  if (!port.empty()) {
    if (port.front() != ':' || port.size() < 2 || port.size() > 6) return false;
    for (char c : port.substr(1))
      if (c < '0' || c > '9') return false;
  }
  return iequal(host, "localhost") || host == "127.0.0.1" || host == "[::1]";
}

bool static_relative_path(std::string_view p, std::string& rel) {
  rel.clear();
  if (p.empty() || p.front() != '/') return false;
  p.remove_prefix(1);
  std::string out;
  while (!p.empty()) {
    const auto slash = p.find('/');
    const std::string_view seg = p.substr(0, slash);
    if (seg.empty() || seg.front() == '.' || seg.find('\\') != std::string_view::npos) return false;
    out.append(seg);
    if (slash == std::string_view::npos) {
      p = {};
    } else {
      out.push_back('/');
      p.remove_prefix(slash + 1);
    }
  }
  if (out.empty() || out.back() == '/') out += "index.html";
  rel = std::move(out);
  return true;
}

std::string_view content_type_for(std::string_view path) {
  const auto dot = path.rfind('.');
  const auto slash = path.rfind('/');
  if (dot == std::string_view::npos || (slash != std::string_view::npos && dot < slash))
    return "application/octet-stream";
  std::string ext;
  for (char c : path.substr(dot + 1)) ext.push_back(lower(c));
  if (ext == "html" || ext == "htm") return "text/html; charset=utf-8";
  if (ext == "js" || ext == "mjs") return "text/javascript; charset=utf-8";
  if (ext == "css") return "text/css; charset=utf-8";
  if (ext == "svg") return "image/svg+xml";
  if (ext == "png") return "image/png";
  if (ext == "json") return "application/json";
  if (ext == "wav") return "audio/wav";
  if (ext == "ogg") return "audio/ogg";
  if (ext == "txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

IngestText parse_ingest_text(std::string_view text, std::uint64_t session, const std::string& url_stream) {
  IngestText r;
  nlohmann::json j;
  try {  // the project's strict reader: a syntax error, a repeated key or a number that overflows
    j = core::parse_json(std::string(text), "message");
  } catch (const core::JsonError& e) {
    r.kind = IngestText::kBadJson;
    r.error = e.what();
    return r;
  }
  if (!j.is_object()) {
    r.kind = IngestText::kBadJson;
    r.error = "not a JSON object";
    return r;
  }
  const auto t = j.find("type");
  if (t == j.end() || !t->is_string()) {
    r.kind = IngestText::kUnknownType;
    r.error = "missing \"type\" (expected \"start\", \"stop\" or \"style\")";
    return r;
  }
  const auto& type = t->get_ref<const std::string&>();
  if (type == "stop") {
    r.kind = IngestText::kStop;
    return r;
  }
  if (type == "style") {
    r.kind = IngestText::kStyle;
    if (const auto st = j.find("stream"); st != j.end()) {
      if (!st->is_string() || !valid_stream_id(st->get_ref<const std::string&>())) {
        r.error = "stream must match [A-Za-z0-9_.-]{1,32}, got " + short_dump(*st);
        return r;
      }
      r.style_stream = st->get<std::string>();
    }
    r.start_ok = true;
    return r;
  }
  if (type != "start") {
    r.kind = IngestText::kUnknownType;
    r.error = "unknown type " + short_dump(*t) + " (expected \"start\", \"stop\" or \"style\")";
    return r;
  }
  r.kind = IngestText::kStart;
  IngestStart& s = r.start;
  for (const auto& [key, val] : j.items()) {
    if (key != "type" && key != "sample_rate" && key != "format" && key != "channels" && key != "stream" &&
        key != "frames" && key != "role" && key != "partner" && key != "publish" && key != "style" && key != "continuous") {
      r.error = "unknown field \"" + key.substr(0, 40) + "\"";
      return r;
    }
  }
  const auto sr = j.find("sample_rate");
  if (sr == j.end()) {
    r.error = "sample_rate is required (an integer 8000-48000)";
    return r;
  }
  const auto srv = json_int(*sr);
  if (!srv || *srv < 8000 || *srv > 48000) {
    r.error = "sample_rate must be an integer 8000-48000, got " + short_dump(*sr);
    return r;
  }
  s.sample_rate = static_cast<std::uint32_t>(*srv);
  const auto fmt = j.find("format");
  if (fmt == j.end()) {
    r.error = "format is required (\"s16le\" or \"f32le\")";
    return r;
  }
  if (fmt->is_string() && fmt->get_ref<const std::string&>() == "s16le") {
    s.format = PcmFormat::s16le;
  } else if (fmt->is_string() && fmt->get_ref<const std::string&>() == "f32le") {
    s.format = PcmFormat::f32le;
  } else {
    r.error = "format must be \"s16le\" or \"f32le\", got " + short_dump(*fmt);
    return r;
  }
  if (const auto ch = j.find("channels"); ch != j.end()) {
    const auto c = json_int(*ch);
    if (!c || *c < 1 || *c > 8) {
      r.error = "channels must be an integer 1-8, got " + short_dump(*ch);
      return r;
    }
    s.channels = static_cast<unsigned>(*c);
  }
  if (const auto st = j.find("stream"); st != j.end()) {
    if (!st->is_string() || !valid_stream_id(st->get_ref<const std::string&>())) {
      r.error = "stream must match [A-Za-z0-9_.-]{1,32}, got " + short_dump(*st);
      return r;
    }
    if (const std::string why = reserved_stream_id(st->get_ref<const std::string&>()); !why.empty()) {
      r.error = "stream \"" + st->get<std::string>() + "\" is reserved (" + why + ")";
      return r;
    }
    s.stream_id = st->get<std::string>();
    if (!url_stream.empty() && s.stream_id != url_stream) {
      r.error = "stream \"" + s.stream_id + "\" differs from the URL's stream=" + url_stream;
      return r;
    }
  } else {
    s.stream_id = url_stream.empty() ? "ws-" + std::to_string(session) : url_stream;
  }
  if (const auto fr = j.find("frames"); fr != j.end()) {
    if (!fr->is_boolean()) {
      r.error = "frames must be true or false, got " + short_dump(*fr);
      return r;
    }
    s.frames = fr->get<bool>();
  }
  if (const auto ro = j.find("role"); ro != j.end()) {
    if (!ro->is_string() || (ro->get_ref<const std::string&>() != "agent" && ro->get_ref<const std::string&>() != "partner")) {
      r.error = "role must be \"agent\" or \"partner\", got " + short_dump(*ro);
      return r;
    }
    s.role = ro->get<std::string>();
  }
  if (const auto pa = j.find("partner"); pa != j.end()) {
    if (!pa->is_string() || !valid_stream_id(pa->get_ref<const std::string&>())) {
      r.error = "partner must be a stream id matching [A-Za-z0-9_.-]{1,32}, got " + short_dump(*pa);
      return r;
    }
    if (s.role == "partner") {
      r.error = "partner: a partner stream has no partner of its own (role is \"partner\")";
      return r;
    }
    if (pa->get_ref<const std::string&>() == s.stream_id) {
      r.error = "partner \"" + s.stream_id + "\" is this stream: an agent listens to another stream";
      return r;
    }
    s.partner = pa->get<std::string>();
  }
  if (const auto pu = j.find("publish"); pu != j.end()) {
    if (!pu->is_boolean()) {
      r.error = "publish must be true or false, got " + short_dump(*pu);
      return r;
    }
    if (s.role != "partner") {
      r.error = "publish: only a partner stream (role \"partner\") has a face to publish or not";
      return r;
    }
    s.publish = pu->get<bool>();
  }
  if (const auto sy = j.find("style"); sy != j.end()) {
    if (!sy->is_object()) {
      r.error = "style must be an object of style fields, got " + short_dump(*sy);
      return r;
    }
    if (s.role == "partner") {
      r.error = "style: a partner stream has no face to style (role is \"partner\")";
      return r;
    }
    s.style_json = sy->dump();
  }
  if (const auto co = j.find("continuous"); co != j.end()) {
    if (!co->is_boolean()) {
      r.error = "continuous must be true or false, got " + short_dump(*co);
      return r;
    }
    if (s.role == "partner" && co->get<bool>()) {
      r.error = "continuous: only an agent's face lives between utterances (role is \"partner\")";
      return r;
    }
    s.continuous = co->get<bool>();
  }
  r.start_ok = true;
  return r;
}

long long hello_epoch(std::string_view hello) {
  const auto j = nlohmann::json::parse(hello.begin(), hello.end(), nullptr, false);
  if (!j.is_object()) return -1;
  const auto s = j.find("stream");
  if (s == j.end() || !s->is_object()) return -1;
  const auto e = s->find("epoch");
  if (e == s->end() || !e->is_number_integer()) return -1;
  return e->get<long long>();
}

PcmDecode decode_pcm(const std::uint8_t* d, std::size_t n, PcmFormat format, unsigned channels,
                     std::vector<float>& mono) {
  PcmDecode r;
  const std::size_t bps = format == PcmFormat::s16le ? 2 : 4;
  const std::size_t frame = bps * channels;
  if (n == 0 || n % frame != 0) {
    r.code = "bad_length";
    r.message = std::to_string(n) + " bytes, " + (n == 0 ? "must be a non-zero multiple of " : "not a multiple of ") +
                std::to_string(frame);
    return r;
  }
  const std::size_t frames = n / frame;
  mono.resize(frames);
  if (format == PcmFormat::s16le) {
    for (std::size_t f = 0; f < frames; ++f) {
      float sum = 0;
      for (unsigned c = 0; c < channels; ++c) {
        const std::uint8_t* p = d + (f * channels + c) * 2;
        const auto q = static_cast<std::int16_t>(static_cast<std::uint16_t>(p[0] | (p[1] << 8)));
        sum += static_cast<float>(q) / 32767.0f;
      }
      mono[f] = channels == 1 ? sum : sum / static_cast<float>(channels);
    }
    return r;
  }
  const auto sample = [&](std::size_t i) {
    const std::uint8_t* p = d + i * 4;
    const std::uint32_t u = std::uint32_t(p[0]) | (std::uint32_t(p[1]) << 8) | (std::uint32_t(p[2]) << 16) |
                            (std::uint32_t(p[3]) << 24);
    return std::bit_cast<float>(u);
  };
  const std::size_t total = frames * channels;
  for (std::size_t i = 0; i < total; ++i) {
    const float v = sample(i);
    if (!std::isfinite(v)) {
      r.code = "nonfinite_samples";
      r.message = std::string(std::isnan(v) ? "NaN" : "Inf") + " at sample " + std::to_string(i) + " (byte " +
                  std::to_string(i * 4) + "); message discarded";
      return r;
    }
  }
  for (std::size_t f = 0; f < frames; ++f) {
    float sum = 0;
    for (unsigned c = 0; c < channels; ++c) {
      float v = sample(f * channels + c);
      if (v > 1.0f) {
        v = 1.0f;
        ++r.clipped;
      } else if (v < -1.0f) {
        v = -1.0f;
        ++r.clipped;
      }
      sum += v;
    }
    mono[f] = channels == 1 ? sum : sum / static_cast<float>(channels);
  }
  return r;
}

std::string error_json(std::string_view code, std::string_view message, bool fatal) {
  nlohmann::ordered_json j;
  j["type"] = "error";
  j["code"] = code;
  if (!message.empty()) j["message"] = message;
  j["fatal"] = fatal;
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string http_error_json(std::string_view code, std::string_view message) {
  nlohmann::ordered_json j;
  j["type"] = "error";
  j["code"] = code;
  if (!message.empty()) j["message"] = message;
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

namespace {
bool line_of_family(std::string_view line, std::string_view name) {
  auto starts = [&](std::string_view prefix) {
    if (line.substr(0, prefix.size()) != prefix) return false;
    const std::string_view rest = line.substr(prefix.size());
    return rest.size() >= name.size() && rest.substr(0, name.size()) == name &&
           (rest.size() == name.size() || rest[name.size()] == ' ' || rest[name.size()] == '{');
  };
  return starts("") || starts("# HELP ") || starts("# TYPE ");
}
}  // namespace

std::string merge_metrics(std::string base, const std::vector<MetricFamily>& families) {
  if (!base.empty() && base.back() != '\n') base.push_back('\n');
  for (const auto& f : families) {
    // Find the end of the last line belonging to this family.
    std::size_t pos = 0, insert_at = std::string::npos;
    while (pos < base.size()) {
      std::size_t eol = base.find('\n', pos);
      if (eol == std::string::npos) eol = base.size();
      if (line_of_family(std::string_view(base).substr(pos, eol - pos), f.name)) insert_at = eol + 1;
      pos = eol + 1;
    }
    std::string block;
    if (insert_at == std::string::npos) {
      block += "# HELP " + f.name + " " + f.help + "\n# TYPE " + f.name + " " + f.type + "\n";
      insert_at = base.size();
    }
    for (const auto& s : f.samples) block += s + "\n";
    if (insert_at > base.size()) insert_at = base.size();
    base.insert(insert_at, block);
  }
  return base;
}

}  // namespace detail
}  // namespace behave::net
