#include "behave/core/formats.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <stdexcept>

namespace behave::core {

namespace {

constexpr std::size_t kGaze0 = 0, kGaze1 = 3, kAngle = 6, kPose = 8, kAu = 11;

// printf's %f is locale-dependent only through the decimal point; the "C" locale is the default of
// every C++ program that never calls setlocale, and we additionally replace any ',' defensively.
std::string printf_fixed(double x, int decimals) {
  char buf[512];
  const int n = std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
  if (n < 0 || static_cast<std::size_t>(n) >= sizeof buf)
    throw std::invalid_argument("formats: value out of printable range");
  std::string s(buf, static_cast<std::size_t>(n));
  for (char& c : s)
    if (c == ',') c = '.';
  // Negative zero after rounding ("-0", "-0.000") → drop the sign.
  if (!s.empty() && s[0] == '-' && s.find_first_not_of("0.", 1) == std::string::npos) s.erase(0, 1);
  return s;
}

void check_decimals(int decimals) {
  if (decimals < 0 || decimals > 9) throw std::invalid_argument("formats: decimals must be 0–9");
}

void renormalise(std::array<double, kNumOutputs>& c, std::size_t i) {
  const double n = std::sqrt(c[i] * c[i] + c[i + 1] * c[i + 1] + c[i + 2] * c[i + 2]);
  if (!(n > 1e-12) || !std::isfinite(n)) {
    c[i] = 0.0;
    c[i + 1] = 0.0;
    c[i + 2] = -1.0;
    return;
  }
  for (std::size_t k = i; k < i + 3; ++k) c[k] /= n;
}

void finish_canonical(std::array<double, kNumOutputs>& c) {
  renormalise(c, kGaze0);
  renormalise(c, kGaze1);
  for (std::size_t i = kAu; i < kNumOutputs; ++i) c[i] = std::clamp(c[i], 0.0, 5.0);
}

std::string uint_str(std::uint64_t x) { return std::to_string(x); }

// Milliseconds → "s.mmm".
std::string ms_str(std::uint64_t ms) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%llu.%03llu", static_cast<unsigned long long>(ms / 1000),
                static_cast<unsigned long long>(ms % 1000));
  return buf;
}

std::string json_escape(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto u = static_cast<unsigned char>(ch);
    switch (ch) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        if (u < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", u);
          out += buf;
        } else {
          out += ch;
        }
    }
  }
  out += '"';
  return out;
}

void append_json_array(std::string& out, const std::array<double, kNumOutputs>& c, std::size_t from,
                       std::size_t count, int decimals) {
  out += '[';
  for (std::size_t i = 0; i < count; ++i) {
    if (i) out += ',';
    out += format_json_number(c[from + i], decimals);
  }
  out += ']';
}

void append_name_array(std::string& out, std::size_t from, std::size_t count) {
  const auto& ch = output_channels();
  out += '[';
  for (std::size_t i = 0; i < count; ++i) {
    if (i) out += ',';
    out += '"';
    out += ch[from + i].name;
    out += '"';
  }
  out += ']';
}

// gaze_0_x … AU45_r of §4.1/§4.2 (29 values: 6 vectors, 2 angles, 3 pose_T, 3 pose_R, 17 AU_r),
// each preceded by ','.
void append_openface_body(std::string& out, const std::array<double, kNumOutputs>& c) {
  for (std::size_t i = kGaze0; i < kAngle; ++i) (out += ',') += format_fixed(c[i], 6);
  for (std::size_t i = kAngle; i < kPose; ++i) (out += ',') += format_fixed(c[i], 3);
  out += ",0.0,0.0,0.0";
  for (std::size_t i = kPose; i < kAu; ++i) (out += ',') += format_fixed(c[i], 3);
  for (std::size_t i = kAu; i < kNumOutputs; ++i) (out += ',') += format_fixed(c[i], 2);
}

void append_au_c(std::string& out, const std::array<double, kNumOutputs>& c, bool threshold) {
  for (std::size_t i = kAu; i < kNumOutputs; ++i) out += (!threshold || c[i] >= 1.0) ? ",1" : ",0";
}

std::string build_openface_columns() {
  const auto& ch = output_channels();
  std::string s = "frame,face_id,timestamp,confidence,success";
  for (std::size_t i = kGaze0; i < kPose; ++i) (s += ',') += ch[i].name;
  s += ",pose_Tx,pose_Ty,pose_Tz";
  for (std::size_t i = kPose; i < kNumOutputs; ++i) (s += ',') += ch[i].name;
  for (std::size_t i = kAu; i < kNumOutputs; ++i) {
    std::string n(ch[i].name);
    n.back() = 'c';  // AU01_r → AU01_c
    (s += ',') += n;
  }
  return s;
}

std::string build_greta_csv_columns() {
  const auto& ch = output_channels();
  std::string s = "timestamp";
  for (std::size_t i = kGaze0; i < kPose; ++i) (s += ',') += ch[i].name;
  s += ",pose_Tx,pose_Ty,pose_Tz";
  for (std::size_t i = kPose; i < kNumOutputs; ++i) (s += ',') += ch[i].name;
  return s;
}

void check_increasing(const std::vector<BehaviourFrame>& frames) {
  for (std::size_t i = 1; i < frames.size(); ++i)
    if (frames[i].seq <= frames[i - 1].seq)
      throw std::invalid_argument("formats: frame seq must be strictly increasing (frame " +
                                  std::to_string(frames[i].seq) + ")");
}

}  // namespace

std::array<double, kNumOutputs> canonical_values(const std::array<float, kNumOutputs>& v,
                                                 std::uint64_t frame_label) {
  std::array<double, kNumOutputs> c{};
  for (std::size_t i = 0; i < kNumOutputs; ++i) {
    if (!std::isfinite(v[i]))
      throw std::invalid_argument("formats: non-finite value in channel " +
                                  std::string(output_channels()[i].name) + " of frame " +
                                  std::to_string(frame_label));
    c[i] = static_cast<double>(v[i]);
  }
  finish_canonical(c);
  return c;
}

std::string format_fixed(double x, int decimals) {
  check_decimals(decimals);
  if (!std::isfinite(x)) throw std::invalid_argument("formats: non-finite value");
  return printf_fixed(x, decimals);
}

std::string format_json_number(double x, int decimals) {
  std::string s = format_fixed(x, decimals);
  if (s.find('.') == std::string::npos) return s + ".0";
  while (s.back() == '0') s.pop_back();
  if (s.back() == '.') s += '0';
  return s;
}

// ---- §2.2 ----

std::string hello_json(const HelloInfo& h) {
  if (h.model.size() > 64) throw std::invalid_argument("formats: model name longer than 64 chars");
  if (!std::isfinite(h.fps) || !(h.fps > 0)) throw std::invalid_argument("formats: bad fps");
  std::string fps = (h.fps == std::floor(h.fps) && h.fps < 1e9) ? printf_fixed(h.fps, 0)
                                                                  : format_json_number(h.fps, 6);
  std::string s = "{\"type\":\"hello\",\"v\":1,\"protocol\":\"behave.frames\",\"daemon\":";
  s += json_escape(h.daemon);
  s += ",\"model\":" + json_escape(h.model);
  s += ",\"fps\":" + fps;
  s += ",\"latency_s\":" + format_json_number(h.latency_s, 3);
  s += ",\"stream\":{\"id\":" + json_escape(h.stream_id);
  s += ",\"epoch\":" + uint_str(h.epoch);
  s += std::string(",\"active\":") + (h.active ? "true" : "false");
  s += ",\"source\":" + json_escape(h.source);
  s += ",\"sample_rate\":" + uint_str(h.sample_rate);
  if (!h.role.empty()) s += ",\"role\":" + json_escape(h.role);
  if (!h.partner.empty()) s += ",\"partner\":" + json_escape(h.partner);
  s += "},\"channels\":{\"au\":";
  append_name_array(s, kAu, kNumAu);
  s += ",\"head\":";
  append_name_array(s, kPose, kNumHead);
  s += ",\"gaze\":";
  append_name_array(s, kGaze0, 6);
  s += ",\"gaze_angle\":";
  append_name_array(s, kAngle, 2);
  s += "},\"units\":{\"t\":\"s\",\"au\":\"0-5\",\"head\":\"rad\",\"gaze\":\"unit\",\"gaze_angle\":"
       "\"rad\"},\"coords\":\"openface-camera\",\"frame_time\":\"centre\"";
  if (!h.extra.empty()) s += "," + h.extra;
  s += '}';
  return s;
}

std::string frame_json(const BehaviourFrame& f, double fps) {
  if (!std::isfinite(fps) || !(fps > 0)) throw std::invalid_argument("formats: bad fps");
  const auto c = canonical_values(f.v, f.seq);
  std::string s = "{\"type\":\"frame\",\"seq\":" + uint_str(f.seq);
  s += ",\"t\":" + format_json_number((static_cast<double>(f.seq) + 0.5) / fps, 6);
  s += ",\"au\":";
  append_json_array(s, c, kAu, kNumAu, 3);
  s += ",\"head\":";
  append_json_array(s, c, kPose, kNumHead, 4);
  s += ",\"gaze\":";
  append_json_array(s, c, kGaze0, 6, 4);
  s += ",\"gaze_angle\":";
  append_json_array(s, c, kAngle, 2, 4);
  s += '}';
  return s;
}

std::string frame_json(const BehaviourFrame& f, const FrameMeta& meta, double fps) {
  std::string s = frame_json(f, fps);
  if (meta.mode.empty() && meta.extra.empty()) return s;
  s.pop_back();
  if (!meta.mode.empty()) s += ",\"mode\":" + json_escape(meta.mode);
  if (!meta.extra.empty()) s += "," + meta.extra;
  s += '}';
  return s;
}

std::string end_json(const EndInfo& e) {
  static constexpr std::array<std::string_view, 6> reasons = {"stop", "idle", "disconnect",
                                                              "gap", "device_lost", "shutdown"};
  if (std::find(reasons.begin(), reasons.end(), e.reason) == reasons.end())
    throw std::invalid_argument("formats: unknown end reason '" + e.reason + "'");
  std::string s = "{\"type\":\"end\",\"stream\":" + json_escape(e.stream);
  s += ",\"epoch\":" + uint_str(e.epoch);
  s += ",\"frames\":" + uint_str(e.frames);
  s += ",\"duration_s\":" + format_json_number(e.duration_s, 6);
  s += ",\"reason\":" + json_escape(e.reason) + '}';
  return s;
}

void write_jsonl(std::ostream& os, const std::vector<BehaviourFrame>& frames, const HelloInfo& hello,
                 const EndInfo& end) {
  HelloInfo h = hello;
  h.fps = kFps;
  EndInfo e = end;
  e.frames = frames.size();
  std::string out = hello_json(h) + '\n';
  for (const auto& f : frames) (out += frame_json(f)) += '\n';
  out += end_json(e) + '\n';
  os << out;
}

void write_jsonl(std::ostream& os, const std::vector<BehaviourFrame>& frames,
                 const std::string& model_name, double duration_s, double latency_s,
                 std::uint32_t sample_rate) {
  HelloInfo h;
  h.model = model_name;
  h.latency_s = latency_s;
  h.stream_id = "generate";
  h.source = "file";
  h.sample_rate = sample_rate;
  EndInfo e;
  e.stream = "generate";
  e.duration_s = duration_s;
  write_jsonl(os, frames, h, e);
}

// ---- §4.1 ----

const std::string& openface_columns() {
  static const std::string s = build_openface_columns();
  return s;
}

std::string greta_zmq_header() { return "HEADER:" + openface_columns(); }

std::string greta_zmq_data(std::uint64_t publisher_frame, const std::array<float, kNumOutputs>& v,
                           bool au_c_threshold) {
  if (publisher_frame == 0) throw std::invalid_argument("formats: publisher frame counts from 1");
  const auto c = canonical_values(v, publisher_frame);
  // timestamp = (frame − 1)/30 s → ms = round(100·(frame − 1)/3), never a tie.
  const std::uint64_t ms = (200 * (publisher_frame - 1) + 3) / 6;
  std::string s = "DATA:" + uint_str(publisher_frame) + ",0," + ms_str(ms) + ",1.00,1";
  append_openface_body(s, c);
  append_au_c(s, c, au_c_threshold);
  return s;
}

// ---- §4.2 ----

const std::string& greta_csv_columns() {
  static const std::string s = build_greta_csv_columns();
  return s;
}

// Times in units of 1/300 s: input centre P(k) = 5(2k+1), output centre Q(j) = 6(2j+1). Row j
// lies in [P(first), P(last)]; it is frame a's values if Q(j) = P(a), else interpolated between
// the frames a, b with P(a) < Q(j) < P(b).
void GretaCsvWriter::push(const BehaviourFrame& f, std::string& out) {
  if (have_ && f.seq <= seq_)
    throw std::invalid_argument("formats: frame seq must be strictly increasing (frame " + std::to_string(f.seq) +
                                " after " + std::to_string(seq_) + ")");
  const auto c = canonical_values(f.v, f.seq);
  auto P = [](std::uint64_t k) { return 5 * (2 * k + 1); };
  auto Q = [](std::uint64_t j) { return 6 * (2 * j + 1); };
  if (!have_) {
    next_row_ = P(f.seq) / 12;  // Q(next_row_ − 1) < P(seq): start here
    while (Q(next_row_) < P(f.seq)) ++next_row_;
  } else {
    for (; Q(next_row_) < P(f.seq); ++next_row_) {
      const std::uint64_t q = Q(next_row_);
      std::array<double, kNumOutputs> r = last_;
      if (P(seq_) != q) {  // strictly between the last frame and this one
        const double w = static_cast<double>(q - P(seq_)) / static_cast<double>(P(f.seq) - P(seq_));
        for (std::size_t i = 0; i < kNumOutputs; ++i) r[i] = last_[i] + w * (c[i] - last_[i]);
        finish_canonical(r);
      }
      out += ms_str((2 * next_row_ + 1) * 20);  // (2j+1)/50 s
      append_openface_body(out, r);
      out += '\n';
    }
  }
  have_ = true;
  seq_ = f.seq;
  last_ = c;
}

void GretaCsvWriter::finish(std::string& out) {
  if (!have_ || 6 * (2 * next_row_ + 1) != 5 * (2 * seq_ + 1)) return;
  out += ms_str((2 * next_row_ + 1) * 20);
  append_openface_body(out, last_);
  out += '\n';
  ++next_row_;
}

void write_greta_csv(std::ostream& os, const std::vector<BehaviourFrame>& frames) {
  check_increasing(frames);
  std::string out = greta_csv_columns() + '\n';
  GretaCsvWriter w;
  for (const auto& f : frames) w.push(f, out);
  w.finish(out);
  os << out;
}

// ---- §5 ----

std::string openface_csv_row(const BehaviourFrame& f, bool au_c_threshold) {
  const auto c = canonical_values(f.v, f.seq);
  // (seq + 0.5)/30 s → ms = round(50·(2·seq + 1)/3), never a tie.
  const std::uint64_t ms = (100 * (2 * f.seq + 1) + 3) / 6;
  std::string out = uint_str(f.seq + 1) + ",0," + ms_str(ms) + ",1.00,1";
  append_openface_body(out, c);
  append_au_c(out, c, au_c_threshold);
  out += '\n';
  return out;
}

void write_openface_csv(std::ostream& os, const std::vector<BehaviourFrame>& frames,
                        bool au_c_threshold) {
  std::string out = openface_columns() + '\n';
  for (const auto& f : frames) out += openface_csv_row(f, au_c_threshold);
  os << out;
}

}  // namespace behave::core
