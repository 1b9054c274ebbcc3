#include "behave/core/corpus.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <set>
#include <sstream>
#include <string_view>
#include <system_error>
#include <utility>

#include <nlohmann/json.hpp>

#include "behave/core/channels.hpp"
#include "behave/core/hash.hpp"
#include "behave/core/json_reader.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace behave::core {

namespace {

namespace fs = std::filesystem;
namespace bf = behave::features;

constexpr int kReasons = static_cast<int>(InvalidReason::count);
constexpr double kPi = 3.14159265358979323846;
constexpr double kFpsD = kFps;  // as a double, for the time arithmetic below
constexpr std::size_t kMaxLineBytes = std::size_t{1} << 20;  // longer CSV lines are refused
constexpr double kMaxTimestampS = 1.0e8;                      // keeps 30·t far inside int64
// At most this many frames without a row (before the first row, or between two rows): the track
// holds every frame of the grid, and one row stamped at 1e8 s asked for 3·10⁹ of them (335 GB,
// found by fuzz_openface_csv). OpenFace writes a row for every video frame, tracked or not.
constexpr std::int64_t kMaxMissingFrames = 60 * 30;

// ---------------------------------------------------------------------------------------------
// Small helpers

std::string fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// A cell or name as shown in a message: quoted, control and non-ASCII bytes escaped, cut short.
std::string show(std::string_view s) {
  std::string out = "\"";
  std::size_t shown = 0;
  for (const char ch : s) {
    if (++shown > 40) {
      out += "...";
      break;
    }
    const auto c = static_cast<unsigned char>(ch);
    if (c >= 0x20 && c < 0x7f && c != '"' && c != '\\') {
      out += ch;
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  return out + "\"";
}

// Text from the input (e.g. a JSON parser's "last read") made safe to print.
std::string printable(std::string_view s) {
  std::string out;
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c >= 0x20 && c < 0x7f) {
      out += ch;
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::string lower(std::string s) {
  for (char& c : s)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return s;
}

// ---------------------------------------------------------------------------------------------
// CSV reading

// Reads a file line by line with bounded memory; lines lose their '\n' and a trailing '\r'.
class LineReader {
 public:
  LineReader(const std::string& path, std::string label) : label_(std::move(label)) {
    f_ = std::fopen(path.c_str(), "rb");
    if (!f_) throw CorpusError(label_ + ": cannot be opened: " + std::strerror(errno));
    buf_.resize(std::size_t{1} << 16);
  }
  // Over text already in memory.
  struct InMemory {};
  LineReader(InMemory, std::string_view text, std::string label)
      : label_(std::move(label)), buf_(text.begin(), text.end()), len_(text.size()), eof_(true) {}
  ~LineReader() {
    if (f_) std::fclose(f_);
  }
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  // False at the end of the file.
  bool next(std::string& line) {
    line.clear();
    for (;;) {
      if (pos_ == len_) {
        if (eof_) {
          if (line.empty() && !pending_) return false;
          pending_ = false;
          ++line_no_;
          if (!line.empty() && line.back() == '\r') line.pop_back();
          return true;
        }
        len_ = std::fread(buf_.data(), 1, buf_.size(), f_);
        pos_ = 0;
        if (len_ == 0) {
          if (std::ferror(f_)) throw CorpusError(label_ + ": read error after line " + std::to_string(line_no_));
          eof_ = true;
        }
        continue;
      }
      const char* start = buf_.data() + pos_;
      const auto* nl = static_cast<const char*>(std::memchr(start, '\n', len_ - pos_));
      const std::size_t take = nl ? static_cast<std::size_t>(nl - start) : len_ - pos_;
      line.append(start, take);
      pending_ = true;
      if (line.size() > kMaxLineBytes)
        throw CorpusError(label_ + ":" + std::to_string(line_no_ + 1) + ": line longer than " +
                          std::to_string(kMaxLineBytes) + " bytes (not an OpenFace CSV?)");
      pos_ += take;
      if (nl) {
        ++pos_;
        ++line_no_;
        pending_ = false;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        return true;
      }
    }
  }
  long line_no() const { return line_no_; }

 private:
  std::string label_;
  std::FILE* f_ = nullptr;
  std::vector<char> buf_;
  std::size_t pos_ = 0, len_ = 0;
  bool eof_ = false, pending_ = false;
  long line_no_ = 0;
};

void split_fields(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      out.push_back(line.substr(start));
      return;
    }
    out.push_back(line.substr(start, comma - start));
    start = comma + 1;
  }
}

// One OpenFace row of the columns we use.
struct CsvRow {
  std::int64_t k = 0;  // grid frame
  long line = 0;
  double t = 0.0;
  double success = 0.0, confidence = 0.0;
  std::int64_t face = 0;
  std::array<double, kNumOutputs> y{};
};

struct CsvData {
  std::vector<CsvRow> rows;  // the rows of the face used, sorted by k, no duplicates
  double t_last = 0.0;
  std::int64_t k_last = 0;
};

CsvData read_openface_csv(LineReader& in, const std::string& label, const CorpusOptions& opt,
                          std::vector<std::string>& warnings) {
  std::string line;
  if (!in.next(line)) throw CorpusError(label + ": empty file (expected an OpenFace CSV with a header line)");

  // Header: names trimmed (OpenFace 2.0 writes ", "), a UTF-8 BOM tolerated.
  std::vector<std::string_view> fields;
  std::string_view header = line;
  if (header.substr(0, 3) == "\xEF\xBB\xBF") header.remove_prefix(3);
  split_fields(header, fields);
  const std::size_t n_fields = fields.size();

  // Used columns: 0 timestamp, 1 success, 2 confidence, 3 face_id (optional), 4.. the 28 outputs.
  constexpr int kTs = 0, kSuccess = 1, kConf = 2, kFace = 3, kOut0 = 4, kUsed = kOut0 + kNumOutputs;
  std::array<std::string, kUsed> names;
  names[kTs] = "timestamp";
  names[kSuccess] = "success";
  names[kConf] = "confidence";
  names[kFace] = "face_id";
  for (int c = 0; c < kNumOutputs; ++c) names[kOut0 + c] = std::string(output_channels()[c].name);
  std::array<long, kUsed> col;
  col.fill(-1);
  for (std::size_t i = 0; i < n_fields; ++i) {
    const std::string_view f = trim(fields[i]);
    for (int u = 0; u < kUsed; ++u) {
      if (f != names[u]) continue;
      if (col[u] >= 0)
        throw CorpusError(label + ":1: column " + names[u] + " appears twice (fields " + std::to_string(col[u] + 1) +
                          " and " + std::to_string(i + 1) + ")");
      col[u] = static_cast<long>(i);
    }
  }
  std::vector<std::string> missing;
  for (int u = 0; u < kUsed; ++u)
    if (u != kFace && col[u] < 0) missing.push_back(names[u]);
  if (!missing.empty()) {
    std::string list;
    for (std::size_t i = 0; i < missing.size() && i < 6; ++i) list += (i ? ", " : "") + missing[i];
    if (missing.size() > 6) list += " and " + std::to_string(missing.size() - 6) + " more";
    if (missing.size() == kUsed - 1)
      throw CorpusError(label + ":1: not an OpenFace CSV header: none of the required columns (" + list +
                        ") is present");
    throw CorpusError(label + ": missing column" + (missing.size() > 1 ? "s " : " ") + list +
                      " (OpenFace 2.x FeatureExtraction output expected)");
  }

  auto cell = [&](int u) -> std::string_view { return trim(fields[static_cast<std::size_t>(col[u])]); };
  auto where = [&](int u) {
    return label + ":" + std::to_string(in.line_no()) + ": column " + names[u] + " (field " +
           std::to_string(col[u] + 1) + ")";
  };
  auto number = [&](int u) -> double {
    const std::string_view s = cell(u);
    if (s.empty()) throw CorpusError(where(u) + ": empty cell, expected a number");
    double v = 0.0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec == std::errc::result_out_of_range && end == s.data() + s.size()) {
      // Below the smallest or above the largest double: 0 or ±Inf (the validity checks judge it).
      const auto e = s.find_first_of("eE");
      const bool tiny = e != std::string_view::npos && e + 1 < s.size() && s[e + 1] == '-';
      v = tiny ? 0.0 : (s.front() == '-' ? -1.0 : 1.0) * std::numeric_limits<double>::infinity();
    } else if (ec != std::errc() || end != s.data() + s.size()) {
      throw CorpusError(where(u) + ": " + show(s) + " is not a number");
    }
    return v;
  };

  std::vector<CsvRow> rows;
  std::set<std::int64_t> faces;
  bool centre_times = false;
  while (in.next(line)) {
    if (trim(line).empty()) continue;
    split_fields(line, fields);
    if (fields.size() != n_fields)
      throw CorpusError(label + ":" + std::to_string(in.line_no()) + ": " + std::to_string(fields.size()) +
                        " fields, the header has " + std::to_string(n_fields));
    CsvRow r;
    r.line = in.line_no();
    const double t = number(kTs);
    if (!std::isfinite(t) || t < -0.5 / kFpsD || t > kMaxTimestampS)
      throw CorpusError(label + ":" + std::to_string(r.line) + ": timestamp " + std::string(cell(kTs)) +
                        " is not a time in seconds within the recording (expected 0 to 1e8)");
    r.t = t;
    // behave's own writers (protocols.md §5) stamp frames with their centre time (k + 0.5)/30;
    // OpenFace stamps k/30. The first row tells which (an OpenFace file cannot start half a
    // frame off the grid), and every row then follows that convention.
    if (rows.empty()) {
      const double frac = kFpsD * t - std::floor(kFpsD * t);
      centre_times = std::abs(frac - 0.5) / kFpsD <= opt.max_timestamp_offset_s;
    }
    const double t_grid = centre_times ? t - 0.5 / kFpsD : t;
    r.k = std::llround(kFpsD * t_grid);
    if (r.k < 0)
      throw CorpusError(label + ":" + std::to_string(r.line) + ": timestamp " + std::string(cell(kTs)) +
                        " is before the start of the recording");
    const double off = std::abs(t_grid - static_cast<double>(r.k) / kFpsD);
    if (off > opt.max_timestamp_offset_s) {
      // The step from the previous row tells the file's own rate (25 fps steps 0.040 s).
      std::string rate;
      if (!rows.empty() && t > rows.back().t)
        rate = "; the rows step " + fixed(t - rows.back().t, 4) + " s, i.e. " + fixed(1.0 / (t - rows.back().t), 2) +
               " fps";
      throw CorpusError(label + ":" + std::to_string(r.line) + ": timestamp " + std::string(cell(kTs)) +
                        " is off the 30 fps grid (nearest frame " + std::to_string(r.k) + " at " +
                        fixed(static_cast<double>(r.k) / kFpsD, 4) + " s is " + fixed(off * 1000.0, 1) +
                        " ms away, tolerance " + fixed(opt.max_timestamp_offset_s * 1000.0, 1) + " ms" + rate +
                        "); convert the video to 30 fps before running OpenFace");
    }
    if (col[kFace] >= 0) {
      const double f = number(kFace);
      if (!(f >= 0.0 && f <= 1.0e6) || f != std::floor(f))
        throw CorpusError(where(kFace) + ": " + show(cell(kFace)) + " is not a face number (0, 1, ...)");
      r.face = static_cast<std::int64_t>(f);
    }
    r.success = number(kSuccess);
    if (std::isfinite(r.success) && r.success != 0.0 && r.success != 1.0)
      throw CorpusError(where(kSuccess) + ": " + show(cell(kSuccess)) + " must be 0 or 1");
    r.confidence = number(kConf);
    for (int c = 0; c < kNumOutputs; ++c) r.y[static_cast<std::size_t>(c)] = number(kOut0 + c);
    faces.insert(r.face);
    rows.push_back(r);
  }
  if (rows.empty()) throw CorpusError(label + ": no data rows after the header");

  if (faces.size() > 1) {
    std::string list;
    for (const auto f : faces) list += (list.empty() ? "" : ", ") + std::to_string(f);
    if (!faces.count(0))
      throw CorpusError(label + ": several faces (face_id " + list + ") and no face 0; keep one face per file");
    warnings.push_back(label + ": " + std::to_string(faces.size()) + " faces (face_id " + list +
                       "); using face 0 only");
    std::erase_if(rows, [](const CsvRow& r) { return r.face != 0; });
  }

  std::stable_sort(rows.begin(), rows.end(), [](const CsvRow& a, const CsvRow& b) { return a.k < b.k; });
  const CsvRow* dup = nullptr;
  const CsvRow* first = nullptr;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    if (rows[i].k != rows[i - 1].k) continue;
    // Rows with equal k are in file order: rows[i] repeats an earlier row.
    if (!dup || rows[i].line < dup->line) {
      dup = &rows[i];
      std::size_t j = i;
      while (j > 0 && rows[j - 1].k == rows[i].k) --j;
      first = &rows[j];
    }
  }
  if (dup)
    throw CorpusError(label + ":" + std::to_string(dup->line) + ": duplicate row for grid frame " +
                      std::to_string(dup->k) + " (timestamp " + fixed(dup->t, 3) + "), already given at line " +
                      std::to_string(first->line));
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const std::int64_t before = i ? rows[i - 1].k : -1;
    if (rows[i].k - before - 1 > kMaxMissingFrames)
      throw CorpusError(label + ":" + std::to_string(rows[i].line) + ": timestamp " + fixed(rows[i].t, 3) + " leaves " +
                        fixed(static_cast<double>(rows[i].k - before - 1) / kFpsD, 3) + " s without rows " +
                        (i ? "after the row at " + fixed(rows[i - 1].t, 3) + " s" : std::string("from the start")) +
                        " (at most " + std::to_string(kMaxMissingFrames / 30) + " s: OpenFace writes a row for every frame)");
  }

  CsvData d;
  d.k_last = rows.back().k;
  d.t_last = static_cast<double>(d.k_last) / kFpsD;  // the grid time of the last row
  d.rows = std::move(rows);
  return d;
}

// ---------------------------------------------------------------------------------------------
// Features and their cache

struct AudioFeatures {
  double audio_s = 0.0;
  std::vector<std::array<float, kNumInputs>> x;
};

AudioFeatures compute_features(const std::string& wav_path, const std::string& label) {
  AudioFeatures af;
  try {
    bf::AudioInfo info;
    const std::vector<float> samples = bf::load_audio(wav_path, &info);
    af.audio_s = info.duration_s();
    bf::Features f = bf::extract(samples);
    af.x.reserve(f.frames.size());
    for (std::size_t i = 0; i < f.frames.size(); ++i) {
      if (f.frames[i].index != i) throw CorpusError(label + ": feature frames out of order (extractor fault)");
      af.x.push_back(f.frames[i].v);
    }
  } catch (const bf::AudioError& e) {
    throw CorpusError(e.what());
  } catch (const std::invalid_argument& e) {
    throw CorpusError(label + ": " + e.what());
  }
  return af;
}

struct WavDigest {
  std::uint64_t size = 0, hash = 0;
};

WavDigest digest_file(const std::string& path, const std::string& label) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw CorpusError(label + ": cannot be opened: " + std::strerror(errno));
  Fnv1a h;
  WavDigest d;
  std::vector<char> buf(std::size_t{1} << 20);
  for (;;) {
    const std::size_t n = std::fread(buf.data(), 1, buf.size(), f);
    if (n == 0) break;
    h.add(buf.data(), n);
    d.size += n;
  }
  const bool err = std::ferror(f) != 0;
  std::fclose(f);
  if (err) throw CorpusError(label + ": read error");
  d.hash = h.value();
  return d;
}

constexpr char kCacheMagic[8] = {'B', 'H', 'V', 'F', 'E', 'A', 'T', '1'};

class Bytes {
 public:
  void raw(const void* p, std::size_t n) {
    const auto* c = static_cast<const char*>(p);
    data.insert(data.end(), c, c + n);
  }
  template <class T>
  void put(T v) {
    raw(&v, sizeof v);
  }
  void str(std::string_view s) {
    put(static_cast<std::uint32_t>(s.size()));
    raw(s.data(), s.size());
  }
  std::vector<char> data;
};

class Cursor {
 public:
  explicit Cursor(const std::vector<char>& d) : d_(d) {}
  template <class T>
  bool get(T& v) {
    if (d_.size() - pos_ < sizeof v) return false;
    std::memcpy(&v, d_.data() + pos_, sizeof v);
    pos_ += sizeof v;
    return true;
  }
  bool str(std::string& s) {
    std::uint32_t n = 0;
    if (!get(n) || d_.size() - pos_ < n) return false;
    s.assign(d_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  std::size_t pos() const { return pos_; }

 private:
  const std::vector<char>& d_;
  std::size_t pos_ = 0;
};

std::string cache_path(const std::string& dir, const WavDigest& w) {
  Fnv1a h;
  h.add(bf::kExtractorName);
  h.add("\0", 1);
  h.add(bf::kExtractorVersion);
  h.add("\0", 1);
  h.add_u64(w.size);
  h.add_u64(w.hash);
  return (fs::path(dir) / (hex64(h.value()) + ".features")).string();
}

std::vector<char> encode_cache(const WavDigest& w, const AudioFeatures& af) {
  Bytes b;
  b.raw(kCacheMagic, sizeof kCacheMagic);
  b.str(bf::kExtractorName);
  b.str(bf::kExtractorVersion);
  b.put(w.size);
  b.put(w.hash);
  b.put(af.audio_s);
  b.put(static_cast<std::uint64_t>(af.x.size()));
  b.put(static_cast<std::uint32_t>(kNumInputs));
  if (!af.x.empty()) b.raw(af.x.data(), af.x.size() * sizeof af.x[0]);
  Fnv1a h;
  h.add(b.data.data(), b.data.size());
  b.put(h.value());
  return std::move(b.data);
}

// The cached features, or the reason the file cannot be trusted.
std::optional<AudioFeatures> decode_cache(const std::vector<char>& d, const WavDigest& w, std::string& why) {
  if (d.size() < sizeof kCacheMagic + 8 || std::memcmp(d.data(), kCacheMagic, sizeof kCacheMagic) != 0) {
    why = "bad header";
    return std::nullopt;
  }
  {
    Fnv1a h;
    h.add(d.data(), d.size() - 8);
    std::uint64_t stored = 0;
    std::memcpy(&stored, d.data() + d.size() - 8, 8);
    if (stored != h.value()) {
      why = "checksum mismatch";
      return std::nullopt;
    }
  }
  Cursor c(d);
  char magic[sizeof kCacheMagic];
  std::string name, version;
  std::uint64_t size = 0, hash = 0, n = 0;
  std::uint32_t width = 0;
  AudioFeatures af;
  for (char& m : magic) c.get(m);
  if (!c.str(name) || !c.str(version) || !c.get(size) || !c.get(hash) || !c.get(af.audio_s) || !c.get(n) ||
      !c.get(width)) {
    why = "truncated header";
    return std::nullopt;
  }
  if (name != bf::kExtractorName || version != bf::kExtractorVersion || size != w.size || hash != w.hash ||
      width != static_cast<std::uint32_t>(kNumInputs)) {
    why = "written for another WAV or extractor";
    return std::nullopt;
  }
  const std::size_t payload = d.size() - 8 - c.pos();
  if (n > payload / sizeof(af.x[0]) || n * sizeof(af.x[0]) != payload || !std::isfinite(af.audio_s) ||
      af.audio_s < 0.0) {
    why = "inconsistent size";
    return std::nullopt;
  }
  af.x.resize(static_cast<std::size_t>(n));
  if (n) std::memcpy(af.x.data(), d.data() + c.pos(), payload);
  return af;
}

bool read_whole(const std::string& path, std::vector<char>& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  in.seekg(0, std::ios::end);
  const std::streamoff n = in.tellg();
  if (n < 0) return false;
  in.seekg(0);
  out.resize(static_cast<std::size_t>(n));
  return n == 0 || static_cast<bool>(in.read(out.data(), n));
}

// Writes atomically (temporary file, then rename); false on any failure. The temporary name is
// unique per process and call, so concurrent writers of one cache never share one.
bool write_atomic(const std::string& path, const std::vector<char>& data) {
  static std::atomic<std::uint64_t> calls{0};
  const std::string tmp = path + ".tmp" + std::to_string(::getpid()) + "-" + std::to_string(calls++);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return false;
    out.write(data.data(), static_cast<std::streamsize>(data.size()));
    out.close();
    if (!out) {
      std::error_code ec;
      fs::remove(tmp, ec);
      return false;
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) fs::remove(tmp, ec);
  return !ec;
}

struct CacheState {
  std::string dir;
  bool disabled = false;
};

AudioFeatures features_for(const std::string& wav_path, const std::string& label, CacheState& cache,
                           Corpus& corpus) {
  if (cache.dir.empty() || cache.disabled) return compute_features(wav_path, label);
  const WavDigest w = digest_file(wav_path, label);
  const std::string cpath = cache_path(cache.dir, w);
  std::error_code ec;
  if (fs::exists(cpath, ec)) {
    std::vector<char> bytes;
    std::string why = "unreadable";
    if (read_whole(cpath, bytes)) {
      if (auto af = decode_cache(bytes, w, why)) {
        ++corpus.cache_hits;
        return std::move(*af);
      }
    }
    corpus.warnings.push_back(label + ": feature cache file " + cpath + " is damaged (" + why +
                              "); features recomputed");
  }
  AudioFeatures af = compute_features(wav_path, label);
  fs::create_directories(cache.dir, ec);
  if (ec || !write_atomic(cpath, encode_cache(w, af))) {
    corpus.warnings.push_back("feature cache " + cache.dir + " cannot be written" +
                              (ec ? ": " + ec.message() : std::string()) + "; caching disabled");
    cache.disabled = true;
  }
  return af;
}

// ---------------------------------------------------------------------------------------------
// corpus.json

using FileMeta = CorpusFileMeta;
using CorpusMeta = CorpusDescription;

CorpusMeta parse_corpus_meta(const std::string& text, const std::string& path) {
  try {
    const nlohmann::json j = parse_json(text, path);
    ObjectReader root(j, "");
    CorpusMeta m;
    root.read("name", m.name);
    root.read("description", m.description);
    root.read("licence", m.licence);
    root.read("openface_version", m.openface_version);
    if (const nlohmann::json* files = root.get("files")) {
      if (!files->is_object())
        root.fail("files = " + show_json(*files) + ": must be an object {\"NAME\": {\"speaker\": ..., \"split\": ...}}");
      for (auto it = files->begin(); it != files->end(); ++it) {
        const std::string p = "files." + printable(it.key());
        if (it.key().empty()) root.fail("files.\"\": a file name must not be empty");
        if (!it->is_object()) root.fail(p + " = " + show_json(*it) + ": must be an object with \"speaker\" and/or \"split\"");
        ObjectReader f(*it, p);
        FileMeta fm;
        f.read_text("speaker", fm.speaker, 256, false);
        f.read_enum("split", fm.split, {"train", "val"});
        f.finish();
        m.files[it.key()] = fm;
      }
    }
    root.finish();
    return m;
  } catch (const JsonError& e) {
    const std::string what = e.what();
    throw CorpusError(what.rfind(path, 0) == 0 ? what : path + ": " + what);
  }
}

CorpusMeta read_corpus_json(const std::string& path) {
  std::vector<char> bytes;
  if (!read_whole(path, bytes)) throw CorpusError(path + ": cannot be read");
  return parse_corpus_meta(std::string(bytes.begin(), bytes.end()), path);
}

// ---------------------------------------------------------------------------------------------
// Options

void validate(const CorpusOptions& o) {
  auto fail = [](const std::string& what) { throw CorpusError("corpus options: " + what); };
  if (o.window_frames < 1 || o.window_frames > 1'000'000)
    fail("window_frames = " + std::to_string(o.window_frames) + ": must be 1-1000000");
  if (o.hop_frames < 1 || o.hop_frames > o.window_frames)
    fail("hop_frames = " + std::to_string(o.hop_frames) + ": must be 1-" + std::to_string(o.window_frames) +
         " (window_frames)");
  if (!(o.min_confidence >= 0.0 && o.min_confidence <= 1.0))
    fail("min_confidence = " + num(o.min_confidence) + ": must be 0 to 1");
  if (o.max_invalid_frames_per_window < 0 || o.max_invalid_frames_per_window > o.window_frames)
    fail("max_invalid_frames_per_window = " + std::to_string(o.max_invalid_frames_per_window) + ": must be 0-" +
         std::to_string(o.window_frames) + " (window_frames)");
  if (!(o.max_length_mismatch_s >= 0.0 && o.max_length_mismatch_s <= 3600.0))
    fail("max_length_mismatch_s = " + num(o.max_length_mismatch_s) + ": must be 0 to 3600");
  if (!(o.val_fraction >= 0.0 && o.val_fraction < 1.0))
    fail("val_fraction = " + num(o.val_fraction) + ": must be at least 0 and below 1");
  if (!(o.max_timestamp_offset_s > 0.0 && o.max_timestamp_offset_s <= 0.5 / kFpsD))
    fail("max_timestamp_offset_s = " + num(o.max_timestamp_offset_s) + ": must be above 0 and at most 1/60 s");
}

// ---------------------------------------------------------------------------------------------
// One file

// Finite, and still finite as the float the tracks store (1e300 is a finite double but an
// infinite float; the fuzzer found such a gaze angle passing as valid).
bool finite_as_float(double v) { return std::isfinite(v) && std::abs(v) <= std::numeric_limits<float>::max(); }

InvalidReason check_row(const CsvRow& r, const CorpusOptions& o, bool& ok) {
  ok = false;
  if (r.success == 0.0) return InvalidReason::no_success;
  if (r.confidence < o.min_confidence) return InvalidReason::low_confidence;
  if (!std::isfinite(r.success) || !std::isfinite(r.confidence)) return InvalidReason::non_finite;
  for (const double v : r.y)
    if (!finite_as_float(v)) return InvalidReason::non_finite;
  for (std::size_t c = kNumGaze + kNumHead; c < kNumOutputs; ++c)
    if (r.y[c] < 0.0 || r.y[c] > 5.0) return InvalidReason::au_range;
  for (std::size_t c = kNumGaze; c < kNumGaze + kNumHead; ++c)
    if (std::abs(r.y[c]) > kPi) return InvalidReason::pose_range;
  for (std::size_t e = 0; e < 2; ++e) {
    const double* g = &r.y[3 * e];
    const double norm = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    if (norm < 0.9 || norm > 1.1) return InvalidReason::gaze_norm;
  }
  ok = true;
  return InvalidReason::count;
}

CorpusFile load_file(const std::string& dir, const std::string& name, const std::string& wav_file,
                     const std::string& csv_file, const CorpusOptions& o, CacheState& cache, Corpus& corpus) {
  std::vector<std::string> warnings;
  LineReader csv_in((fs::path(dir) / csv_file).string(), csv_file);
  const CsvData csv = read_openface_csv(csv_in, csv_file, o, warnings);
  const AudioFeatures af = features_for((fs::path(dir) / wav_file).string(), wav_file, cache, corpus);

  CorpusFile f;
  f.name = name;
  f.audio_s = af.audio_s;
  f.csv_s = csv.t_last + 1.0 / kFpsD;
  const double diff = std::abs(f.audio_s - f.csv_s);
  if (diff > o.max_length_mismatch_s)
    throw CorpusError(name + ": " + wav_file + " lasts " + fixed(f.audio_s, 3) + " s but " + csv_file +
                      " covers " + fixed(f.csv_s, 3) + " s (last timestamp " + fixed(csv.t_last, 3) +
                      " s + 1/30 s): they differ by " + fixed(diff, 3) + " s, more than max_length_mismatch_s = " +
                      num(o.max_length_mismatch_s) + " s");
  const std::size_t n =
      std::min(af.x.size(), static_cast<std::size_t>(csv.k_last) + 1);  // the common part, in frames
  if (diff > 1.0 / kFpsD)
    warnings.push_back(name + ": " + wav_file + " lasts " + fixed(f.audio_s, 3) + " s, " + csv_file + " covers " +
                       fixed(f.csv_s, 3) + " s; using the common " + fixed(static_cast<double>(n) / kFpsD, 3) +
                       " s (" + std::to_string(n) + " frames)");

  f.x.assign(af.x.begin(), af.x.begin() + static_cast<std::ptrdiff_t>(n));
  f.y.assign(n, {});
  f.valid.assign(n, 0);
  std::vector<std::uint8_t> has_row(n, 0);
  for (const CsvRow& r : csv.rows) {
    if (r.k >= static_cast<std::int64_t>(n)) break;
    const auto k = static_cast<std::size_t>(r.k);
    has_row[k] = 1;
    bool ok = false;
    InvalidReason why = check_row(r, o, ok);
    if (ok) {
      for (const float v : f.x[k])
        if (!std::isfinite(v)) {
          ok = false;
          why = InvalidReason::non_finite;
          break;
        }
    }
    if (!ok) {
      ++f.invalid[static_cast<std::size_t>(why)];
      continue;
    }
    f.valid[k] = 1;
    for (std::size_t c = 0; c < kNumOutputs; ++c) f.y[k][c] = static_cast<float>(r.y[c]);
  }
  for (std::size_t k = 0; k < n; ++k)
    if (!has_row[k]) ++f.invalid[static_cast<std::size_t>(InvalidReason::missing_row)];
  if (static_cast<int>(n) < o.window_frames)
    warnings.push_back(name + ": " + std::to_string(n) + " frames (" + fixed(static_cast<double>(n) / kFpsD, 2) +
                       " s) is shorter than one window (" + std::to_string(o.window_frames) +
                       " frames); it gives no window");
  corpus.warnings.insert(corpus.warnings.end(), warnings.begin(), warnings.end());
  return f;
}

// ---------------------------------------------------------------------------------------------
// Split

// A uniform draw in [0, 1) from FNV-1a 64 of (seed, key). FNV-1a's top bits barely depend on
// the last bytes ("take01" and "take02" would draw the same), so the splitmix64 finaliser mixes
// them before the top 53 bits are used.
double unit_hash(std::uint64_t seed, const std::string& key) {
  Fnv1a h;
  h.add_u64(seed);
  h.add(key);
  std::uint64_t x = h.value();
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ull;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebull;
  x ^= x >> 31;
  return static_cast<double>(x >> 11) * 0x1.0p-53;
}

void split_files(Corpus& c, const CorpusOptions& o) {
  auto& files = c.files;
  bool speakers = false;
  for (const auto& f : files) speakers = speakers || !f.speaker.empty();
  auto unit_key = [&](const CorpusFile& f, bool by_speaker) {
    return by_speaker && !f.speaker.empty() ? "speaker\n" + f.speaker : "file\n" + f.name;
  };
  bool by_speaker = speakers;
  if (by_speaker && files.size() >= 2 && o.val_fraction > 0.0) {
    std::set<std::string> units;
    for (const auto& f : files) units.insert(unit_key(f, true));
    if (units.size() < 2) {
      by_speaker = false;
      c.warnings.push_back("all files are from speaker " + files.front().speaker +
                           ": the split is by file, not speaker-disjoint");
    }
  }

  struct Unit {
    double u = 0.0;
    std::vector<std::size_t> free;  // files without an explicit split
    int explicit_train = 0, explicit_val = 0;
    bool val = false;
  };
  std::map<std::string, Unit> units;
  for (std::size_t i = 0; i < files.size(); ++i) {
    Unit& u = units[unit_key(files[i], by_speaker)];
    if (!files[i].explicit_split) u.free.push_back(i);
    else if (files[i].validation) ++u.explicit_val;
    else ++u.explicit_train;
  }
  std::vector<Unit*> free_units;
  for (auto& [key, u] : units) {
    if (u.explicit_train && u.explicit_val && !u.free.empty())
      c.warnings.push_back("corpus.json puts files of " +
                           (key.rfind("speaker\n", 0) == 0 ? "speaker " + key.substr(8) : key.substr(5)) +
                           " in both splits; its other files are split by hash");
    if (u.free.empty()) continue;
    if (u.explicit_train && !u.explicit_val) {
      u.val = false;  // follow the explicit files of the same speaker
    } else if (u.explicit_val && !u.explicit_train) {
      u.val = true;
    } else {
      u.u = unit_hash(o.seed, key);
      u.val = u.u < o.val_fraction;
      free_units.push_back(&u);
    }
  }
  auto count = [&](bool val) {
    std::size_t n = 0;
    for (const auto& [key, u] : units) {
      n += static_cast<std::size_t>(val ? u.explicit_val : u.explicit_train);
      if (u.val == val) n += u.free.size();
    }
    return n;
  };
  if (files.size() >= 2 && o.val_fraction > 0.0 && !free_units.empty()) {
    if (count(false) == 0) {
      auto* best = *std::max_element(free_units.begin(), free_units.end(),
                                     [](const Unit* a, const Unit* b) { return a->u < b->u; });
      best->val = false;
    }
    if (count(true) == 0) {
      Unit* best = nullptr;
      for (Unit* u : free_units)
        if (!u->val && count(false) > u->free.size() && (!best || u->u < best->u)) best = u;
      if (best) best->val = true;
    }
  }
  for (auto& [key, u] : units)
    for (const std::size_t i : u.free) files[i].validation = u.val;
  if (o.val_fraction > 0.0 && count(true) == 0)
    c.warnings.push_back("no validation file (" + std::to_string(files.size()) + " file" +
                         (files.size() == 1 ? "" : "s") + ")");

  Fnv1a h;
  for (const auto& f : files) {
    h.add(f.name);
    h.add("\0", 1);
    h.add(f.validation ? "val" : "train");
    h.add("\n", 1);
  }
  c.split_hash = hex64(h.value());
}

}  // namespace

// ---------------------------------------------------------------------------------------------

const char* invalid_reason_name(InvalidReason r) {
  switch (r) {
    case InvalidReason::missing_row: return "missing_row";
    case InvalidReason::no_success: return "no_success";
    case InvalidReason::low_confidence: return "low_confidence";
    case InvalidReason::non_finite: return "non_finite";
    case InvalidReason::au_range: return "au_range";
    case InvalidReason::pose_range: return "pose_range";
    case InvalidReason::gaze_norm: return "gaze_norm";
    case InvalidReason::count: break;
  }
  return "unknown";
}

std::int64_t Corpus::frames() const {
  std::int64_t n = 0;
  for (const auto& f : files) n += static_cast<std::int64_t>(f.valid.size());
  return n;
}

double Corpus::hours() const { return static_cast<double>(frames()) / kFpsD / 3600.0; }

std::array<std::int64_t, kReasons> Corpus::invalid_frames() const {
  std::array<std::int64_t, kReasons> total{};
  for (const auto& f : files)
    for (int r = 0; r < kReasons; ++r) total[static_cast<std::size_t>(r)] += f.invalid[static_cast<std::size_t>(r)];
  return total;
}

std::string Corpus::summary() const {
  std::set<std::string> speakers;
  std::size_t n_val = 0;
  for (const auto& f : files) {
    if (!f.speaker.empty()) speakers.insert(f.speaker);
    n_val += f.validation ? 1 : 0;
  }
  std::ostringstream s;
  s << "corpus " << (name.empty() ? "(unnamed)" : name) << ": " << files.size() << " files";
  if (!speakers.empty()) s << " (" << speakers.size() << " speakers)";
  s << ", " << fixed(hours(), 3) << " h, " << frames() << " frames";
  if (files_skipped) s << "; " << files_skipped << " skipped (" << files_unpaired << " unpaired, " << files_bad << " bad)";
  s << "\nsplit: " << files.size() - n_val << " training, " << n_val << " validation files (hash " << split_hash << ")";
  const auto inv = invalid_frames();
  std::int64_t total = 0;
  std::string per;
  for (int r = 0; r < kReasons; ++r) {
    total += inv[static_cast<std::size_t>(r)];
    per += std::string(r ? ", " : "") + invalid_reason_name(static_cast<InvalidReason>(r)) + " " +
           std::to_string(inv[static_cast<std::size_t>(r)]);
  }
  s << "\ninvalid frames: " << total << " (" << per << ")";
  s << "\nwindows: " << train.size() << " training, " << val.size() << " validation kept; " << windows_dropped
    << " dropped";
  return s.str();
}

namespace {

BehaviourTrack behaviour_track(LineReader& in, const std::string& path, const CorpusOptions& options) {
  BehaviourTrack tr;
  tr.name = fs::path(path).stem().string();
  const CsvData csv = read_openface_csv(in, path, options, tr.warnings);
  const auto n = static_cast<std::size_t>(csv.k_last) + 1;
  tr.csv_s = csv.t_last + 1.0 / kFpsD;
  tr.y.assign(n, {});
  tr.valid.assign(n, 0);
  std::vector<std::uint8_t> has_row(n, 0);
  for (const CsvRow& r : csv.rows) {
    const auto k = static_cast<std::size_t>(r.k);
    has_row[k] = 1;
    bool ok = false;
    const InvalidReason why = check_row(r, options, ok);
    if (!ok) {
      ++tr.invalid[static_cast<std::size_t>(why)];
      if (why == InvalidReason::non_finite && tr.first_non_finite.empty()) {
        std::string col = !std::isfinite(r.success) ? "success" : !std::isfinite(r.confidence) ? "confidence" : "";
        for (std::size_t c = 0; c < kNumOutputs && col.empty(); ++c)
          if (!finite_as_float(r.y[c])) col = std::string(output_channels()[c].name);
        tr.first_non_finite = path + ":" + std::to_string(r.line) + ": column " + col;
      }
      continue;
    }
    tr.valid[k] = 1;
    for (std::size_t c = 0; c < kNumOutputs; ++c) tr.y[k][c] = static_cast<float>(r.y[c]);
  }
  for (std::size_t k = 0; k < n; ++k)
    if (!has_row[k]) ++tr.invalid[static_cast<std::size_t>(InvalidReason::missing_row)];
  return tr;
}

}  // namespace

BehaviourTrack read_behaviour_csv(const std::string& path, const CorpusOptions& options) {
  validate(options);
  LineReader in(path, path);
  return behaviour_track(in, path, options);
}

CorpusDescription parse_corpus_json(const std::string& text, const std::string& label) {
  return parse_corpus_meta(text, label);
}

BehaviourTrack parse_behaviour_csv(std::string_view text, const std::string& label, const CorpusOptions& options) {
  validate(options);
  LineReader in(LineReader::InMemory{}, text, label);
  return behaviour_track(in, label, options);
}

Corpus load_corpus(const std::string& dir, const CorpusOptions& options, const CorpusProgress& progress) {
  validate(options);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw CorpusError(dir + ": not a directory (expected a corpus of NAME.wav + NAME.csv)");

  Corpus corpus;
  CorpusMeta meta;
  const fs::path json_path = fs::path(dir) / "corpus.json";
  if (fs::exists(json_path, ec)) meta = read_corpus_json(json_path.string());
  corpus.name = meta.name.empty() ? fs::path(dir).lexically_normal().filename().string() : meta.name;
  if (corpus.name.empty()) corpus.name = fs::path(dir).lexically_normal().parent_path().filename().string();
  corpus.description = meta.description;
  corpus.licence = meta.licence;
  corpus.openface_version = meta.openface_version;

  // NAME → the .wav and .csv file names (extensions compared case-insensitively).
  std::map<std::string, std::pair<std::vector<std::string>, std::vector<std::string>>> found;
  fs::directory_iterator it(dir, ec);
  if (ec) throw CorpusError(dir + ": cannot be listed: " + ec.message());
  for (; it != fs::directory_iterator(); it.increment(ec)) {
    if (ec) throw CorpusError(dir + ": cannot be listed: " + ec.message());
    std::error_code ec2;
    if (!it->is_regular_file(ec2)) continue;
    const fs::path p = it->path();
    const std::string ext = lower(p.extension().string());
    if (ext == ".wav") found[p.stem().string()].first.push_back(p.filename().string());
    else if (ext == ".csv") found[p.stem().string()].second.push_back(p.filename().string());
  }

  struct Pair {
    std::string name, wav, csv;
  };
  std::vector<Pair> pairs;
  std::vector<std::string> ambiguous;
  for (const auto& [name, files] : found) {
    const auto& [wavs, csvs] = files;
    if (wavs.empty() || csvs.empty()) {
      const std::string have = wavs.empty() ? csvs.front() : wavs.front();
      corpus.warnings.push_back(have + " has no " + name + (wavs.empty() ? ".wav" : ".csv") + "; skipped");
      ++corpus.files_unpaired;
      continue;
    }
    if (wavs.size() > 1 || csvs.size() > 1) {
      std::string list;
      for (const auto& w : wavs) list += (list.empty() ? "" : ", ") + w;
      for (const auto& c : csvs) list += ", " + c;
      ambiguous.push_back(name + ": ambiguous pair (" + list + "); keep one .wav and one .csv per name");
      continue;
    }
    pairs.push_back({name, wavs.front(), csvs.front()});
  }
  for (const auto& [name, fm] : meta.files)
    if (const auto f = found.find(name); f == found.end() || f->second.first.empty() || f->second.second.empty())
      corpus.warnings.push_back(json_path.filename().string() + ": files." + name + ": no pair " + name + ".wav + " +
                                name + ".csv in the corpus; ignored");

  const int total = static_cast<int>(pairs.size() + ambiguous.size());
  if (total == 0)
    throw CorpusError(dir + ": empty corpus: no NAME.wav + NAME.csv pair" +
                      (corpus.files_unpaired ? " (" + std::to_string(corpus.files_unpaired) + " unpaired files)"
                                             : std::string()));
  std::string first_bad;
  for (const auto& msg : ambiguous) {
    if (!options.skip_bad_files) throw CorpusError(msg);
    corpus.warnings.push_back("skipped: " + msg);
    ++corpus.files_bad;
    if (first_bad.empty()) first_bad = msg;
  }

  CacheState cache{options.cache_dir};
  int done = static_cast<int>(ambiguous.size());
  for (const Pair& p : pairs) {
    if (progress) progress(done, total, p.name);
    ++done;
    try {
      CorpusFile f = load_file(dir, p.name, p.wav, p.csv, options, cache, corpus);
      if (const auto m = meta.files.find(p.name); m != meta.files.end()) {
        f.speaker = m->second.speaker;
        f.explicit_split = !m->second.split.empty();
        f.validation = m->second.split == "val";
      }
      corpus.files.push_back(std::move(f));
    } catch (const CorpusError& e) {
      if (!options.skip_bad_files) throw;
      corpus.warnings.push_back(std::string("skipped: ") + e.what());
      ++corpus.files_bad;
      if (first_bad.empty()) first_bad = e.what();
    }
  }
  corpus.files_skipped = corpus.files_unpaired + corpus.files_bad;
  if (corpus.files.empty())
    throw CorpusError(dir + ": no usable file: " +
                      (total == 1 ? std::string("the only pair was") : "all " + std::to_string(total) + " pairs were") +
                      " skipped as bad (first: " + first_bad + ")");

  split_files(corpus, options);

  // Windows: window_frames every hop_frames per file; dropped if too many invalid frames.
  const auto W = static_cast<std::size_t>(options.window_frames);
  const auto H = static_cast<std::size_t>(options.hop_frames);
  std::size_t longest = 0;
  const CorpusFile* longest_file = nullptr;
  std::int64_t train_cut = 0, train_dropped = 0;
  for (std::size_t fi = 0; fi < corpus.files.size(); ++fi) {
    const CorpusFile& f = corpus.files[fi];
    if (f.valid.size() >= longest) {
      longest = f.valid.size();
      longest_file = &f;
    }
    if (f.valid.size() < W) continue;
    std::vector<std::int64_t> bad(f.valid.size() + 1, 0);  // prefix counts of invalid frames
    for (std::size_t k = 0; k < f.valid.size(); ++k) bad[k + 1] = bad[k] + (f.valid[k] ? 0 : 1);
    for (std::size_t s = 0; s + W <= f.valid.size(); s += H) {
      if (!f.validation) ++train_cut;
      if (bad[s + W] - bad[s] > options.max_invalid_frames_per_window) {
        ++corpus.windows_dropped;
        if (!f.validation) ++train_dropped;
        continue;
      }
      (f.validation ? corpus.val : corpus.train).push_back({static_cast<int>(fi), static_cast<int>(s)});
    }
  }
  if (longest < W)
    throw CorpusError(dir + ": the corpus is too short for one window of " + std::to_string(W) + " frames (" +
                      fixed(static_cast<double>(W) / kFpsD, 2) + " s): the longest file, " + longest_file->name +
                      ", has " + std::to_string(longest) + " frames (" + fixed(static_cast<double>(longest) / kFpsD, 2) +
                      " s)");
  if (corpus.train.empty()) {
    std::string why;
    if (train_cut == 0)
      why = "no training file is as long as one window (" + std::to_string(corpus.val.size()) +
            " validation windows)";
    else
      why = "all " + std::to_string(train_dropped) + " training windows have more than " +
            std::to_string(options.max_invalid_frames_per_window) + " invalid frames";
    const auto inv = corpus.invalid_frames();
    std::string per;
    for (int r = 0; r < kReasons; ++r)
      if (inv[static_cast<std::size_t>(r)])
        per += std::string(per.empty() ? "" : ", ") + invalid_reason_name(static_cast<InvalidReason>(r)) + " " +
               std::to_string(inv[static_cast<std::size_t>(r)]);
    throw CorpusError(dir + ": no training window left: " + why +
                      (per.empty() ? std::string() : " (invalid frames: " + per + ")"));
  }

  // Min-max ranges on the valid frames of the kept training windows.
  std::array<double, kNumInputs> xmin, xmax;
  std::array<double, kNumOutputs> ymin, ymax;
  xmin.fill(std::numeric_limits<double>::infinity());
  xmax.fill(-std::numeric_limits<double>::infinity());
  ymin.fill(std::numeric_limits<double>::infinity());
  ymax.fill(-std::numeric_limits<double>::infinity());
  std::int64_t fitted = 0;
  {
    std::vector<std::vector<std::uint8_t>> used(corpus.files.size());
    for (const Window& w : corpus.train) {
      auto& u = used[static_cast<std::size_t>(w.file)];
      if (u.empty()) u.assign(corpus.files[static_cast<std::size_t>(w.file)].valid.size(), 0);
      std::fill(u.begin() + w.start, u.begin() + w.start + static_cast<std::ptrdiff_t>(W), 1);
    }
    for (std::size_t fi = 0; fi < corpus.files.size(); ++fi) {
      const CorpusFile& f = corpus.files[fi];
      for (std::size_t k = 0; k < used[fi].size(); ++k) {
        if (!used[fi][k] || !f.valid[k]) continue;
        ++fitted;
        for (std::size_t c = 0; c < static_cast<std::size_t>(kNumInputs); ++c) {
          xmin[c] = std::min(xmin[c], static_cast<double>(f.x[k][c]));
          xmax[c] = std::max(xmax[c], static_cast<double>(f.x[k][c]));
        }
        for (std::size_t c = 0; c < kNumOutputs; ++c) {
          ymin[c] = std::min(ymin[c], static_cast<double>(f.y[k][c]));
          ymax[c] = std::max(ymax[c], static_cast<double>(f.y[k][c]));
        }
      }
    }
  }
  if (fitted == 0)
    throw CorpusError(dir + ": no valid frame in the training windows to fit the normalisation (max_invalid_frames_per_window = " +
                      std::to_string(options.max_invalid_frames_per_window) + ")");
  auto fit = [&](double lo, double hi, const std::string& what) {
    if (hi > lo) return MinMax{lo, hi};
    corpus.warnings.push_back(what + " is constant (" + num(lo) +
                              ") on the training frames; its range is stored as [min, min + 1] (scale 1)");
    return MinMax{lo, lo + 1.0};
  };
  const auto& in_names = bf::feature_names();
  for (std::size_t c = 0; c < static_cast<std::size_t>(kNumInputs); ++c)
    corpus.input_range[c] = fit(xmin[c], xmax[c], "input " + in_names[c]);
  for (std::size_t c = 0; c < kNumOutputs; ++c)
    corpus.output_range[c] = fit(ymin[c], ymax[c], "output " + std::string(output_channels()[c].name));
  return corpus;
}

}  // namespace behave::core
