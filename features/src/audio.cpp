// Audio files (libsndfile) and resampling (libsoxr), validated (design.md "What bad input gets").
#include "behave/features/audio.hpp"

#include <sndfile.h>
#include <soxr.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "behave/features/extractor.hpp"

namespace behave::features {

namespace {

std::string subtype_name(int format) {
  switch (format & SF_FORMAT_SUBMASK) {
    case SF_FORMAT_PCM_S8: return "PCM 8-bit signed";
    case SF_FORMAT_PCM_U8: return "PCM 8-bit unsigned";
    case SF_FORMAT_PCM_16: return "PCM 16-bit";
    case SF_FORMAT_PCM_24: return "PCM 24-bit";
    case SF_FORMAT_PCM_32: return "PCM 32-bit";
    case SF_FORMAT_FLOAT: return "float 32-bit";
    case SF_FORMAT_DOUBLE: return "float 64-bit";
    case SF_FORMAT_VORBIS: return "Vorbis";
    case SF_FORMAT_OPUS: return "Opus";
    case SF_FORMAT_ALAW: return "A-law";
    case SF_FORMAT_ULAW: return "u-law";
    default: return "subtype 0x" + std::to_string(format & SF_FORMAT_SUBMASK);
  }
}

std::string major_name(int format) {
  SF_FORMAT_INFO fi{};
  fi.format = format & SF_FORMAT_TYPEMASK;
  if (sf_command(nullptr, SFC_GET_FORMAT_INFO, &fi, sizeof(fi)) == 0 && fi.name) {
    std::string n = fi.name;
    const auto p = n.find(' ');
    return p == std::string::npos ? n : n.substr(0, p);
  }
  return "audio";
}

// libsndfile 1.2 (up to 1.2.2 at least, upstream issue #1118) loops forever inside sf_open on a
// WAV whose LIST chunk holds a subchunk larger than the LIST itself. Before libsndfile sees a
// RIFF/RIFX/RF64 WAVE file, its chunks are walked here and such a file is refused, naming the
// byte. `read(offset, n, out)` reads up to n bytes at offset and returns how many it read.
template <class Read>
std::string riff_problem(std::uint64_t size, Read&& read) {
  unsigned char h[12];
  if (size < 12 || read(0, 12, h) != 12) return {};
  const bool riff = std::memcmp(h, "RIFF", 4) == 0, rifx = std::memcmp(h, "RIFX", 4) == 0,
             rf64 = std::memcmp(h, "RF64", 4) == 0;
  if (!(riff || rifx || rf64) || std::memcmp(h + 8, "WAVE", 4) != 0) return {};
  const auto u32 = [&](const unsigned char* b) {
    return rifx ? (std::uint32_t{b[0]} << 24) | (std::uint32_t{b[1]} << 16) | (std::uint32_t{b[2]} << 8) | b[3]
                : (std::uint32_t{b[3]} << 24) | (std::uint32_t{b[2]} << 16) | (std::uint32_t{b[1]} << 8) | b[0];
  };
  constexpr std::uint64_t kMaxList = std::uint64_t{16} << 20;  // metadata, not audio
  constexpr int kMaxChunks = 10000;
  std::uint64_t rf64_data = 0;
  std::uint64_t pos = 12;
  std::vector<unsigned char> list;
  for (int chunks = 0; pos + 8 <= size; ++chunks) {
    if (chunks == kMaxChunks) return "more than " + std::to_string(kMaxChunks) + " RIFF chunks (not a WAV file)";
    unsigned char c[8];
    if (read(pos, 8, c) != 8) return {};
    std::uint64_t sz = u32(c + 4);
    const std::uint64_t body = pos + 8;
    if (rf64 && std::memcmp(c, "ds64", 4) == 0 && sz >= 16) {
      unsigned char d[16];
      if (read(body, 16, d) == 16)
        for (int i = 7; i >= 0; --i) rf64_data = (rf64_data << 8) | d[8 + i];
    }
    if (rf64 && std::memcmp(c, "data", 4) == 0 && sz == 0xFFFFFFFFu) sz = rf64_data;
    if (std::memcmp(c, "LIST", 4) == 0) {
      if (sz > size - body)
        return "byte " + std::to_string(pos) + ": LIST chunk of " + std::to_string(sz) +
               " bytes runs past the end of the file (" + std::to_string(size) + " bytes)";
      if (sz > kMaxList)
        return "byte " + std::to_string(pos) + ": LIST chunk of " + std::to_string(sz) + " bytes (metadata over " +
               std::to_string(kMaxList >> 20) + " MiB)";
      list.resize(static_cast<std::size_t>(sz));
      if (read(body, sz, list.data()) != sz) return {};
      for (std::uint64_t p = 4; p + 8 <= sz;) {  // after the list type ("INFO", "adtl")
        const std::uint64_t sub = u32(list.data() + p + 4);
        if (sub > sz - p - 8)
          return "byte " + std::to_string(body + p) + ": LIST subchunk of " + std::to_string(sub) +
                 " bytes runs past its LIST chunk (" + std::to_string(sz - p - 8) + " bytes left)";
        p += 8 + sub + (sub & 1);
      }
    }
    pos = body + sz + (sz & 1);
  }
  return {};
}

// The libsndfile handle, closed on every path.
struct SndFile {
  SNDFILE* f = nullptr;
  SF_INFO info{};
  ~SndFile() {
    if (f) sf_close(f);
  }
};

// The checks every opened file gets, whatever it was opened from.
void check_opened(const std::string& path, SndFile& sf) {
  if (!sf.f) {
    throw AudioError(path + ": not a readable audio file (" + sf_strerror(nullptr) + ")");
  }
  if (sf.info.channels < 1) throw AudioError(path + ": header declares " + std::to_string(sf.info.channels) + " channels");
  if (sf.info.channels > kMaxChannels)
    throw AudioError(path + ": " + std::to_string(sf.info.channels) + " channels; at most " +
                     std::to_string(kMaxChannels) + " are supported");
  if (sf.info.samplerate < kMinInputRateHz || sf.info.samplerate > kMaxInputRateHz)
    throw AudioError(path + ": sample rate " + std::to_string(sf.info.samplerate) + " Hz; must be " +
                     std::to_string(kMinInputRateHz) + "-" + std::to_string(kMaxInputRateHz) + " Hz");
  if (sf.info.frames <= 0) throw AudioError(path + ": contains no audio samples");
}

void open_checked(const std::string& path, SndFile& sf) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw AudioError(path + ": no such file");
  if (std::filesystem::is_directory(path, ec)) throw AudioError(path + ": is a directory, not an audio file");
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw AudioError(path + ": cannot be read: " + std::strerror(errno));
    if (probe.peek() == std::ifstream::traits_type::eof()) throw AudioError(path + ": empty file (0 bytes)");
  }
  {
    std::ifstream in(path, std::ios::binary);
    const auto size = static_cast<std::uint64_t>(std::filesystem::file_size(path, ec));
    const std::string why = riff_problem(size, [&](std::uint64_t off, std::uint64_t n, unsigned char* out) {
      in.clear();
      in.seekg(static_cast<std::streamoff>(off));
      in.read(reinterpret_cast<char*>(out), static_cast<std::streamsize>(n));
      return static_cast<std::uint64_t>(in.gcount());
    });
    if (!why.empty()) throw AudioError(path + ": malformed WAV file: " + why);
  }
  sf.f = sf_open(path.c_str(), SFM_READ, &sf.info);
  check_opened(path, sf);
}

// libsndfile's virtual I/O over a read-only buffer.
struct MemoryFile {
  const unsigned char* data = nullptr;
  sf_count_t size = 0, pos = 0;
};
sf_count_t mem_length(void* u) { return static_cast<MemoryFile*>(u)->size; }
sf_count_t mem_seek(sf_count_t offset, int whence, void* u) {
  auto* m = static_cast<MemoryFile*>(u);
  sf_count_t base = whence == SEEK_SET ? 0 : whence == SEEK_CUR ? m->pos : m->size;
  // As lseek: before the start is an error, past the end is allowed (reads there return 0).
  if (offset < -base || offset > std::numeric_limits<sf_count_t>::max() - base) return -1;
  m->pos = base + offset;
  return m->pos;
}
sf_count_t mem_read(void* ptr, sf_count_t count, void* u) {
  auto* m = static_cast<MemoryFile*>(u);
  if (count <= 0 || m->pos >= m->size) return 0;
  const sf_count_t n = std::min(count, m->size - m->pos);
  if (n > 0) std::memcpy(ptr, m->data + m->pos, static_cast<std::size_t>(n));
  m->pos += n;
  return n;
}
sf_count_t mem_write(const void*, sf_count_t, void*) { return 0; }
sf_count_t mem_tell(void* u) { return static_cast<MemoryFile*>(u)->pos; }

// A WAV file whose data chunk claims more bytes than the file holds is truncated; libsndfile
// reads what is there and only notes it in its log.
void check_truncation(const std::string& path, SndFile& sf) {
  char log[4096] = {0};
  sf_command(sf.f, SFC_GET_LOG_INFO, log, sizeof(log));
  const std::string s(log);
  if (s.find("should be") != std::string::npos || s.find("truncated") != std::string::npos ||
      s.find("Truncated") != std::string::npos) {
    throw AudioError(path + ": truncated file (the header promises more audio than the file holds)");
  }
}

AudioInfo to_info(const std::string& path, const SndFile& sf) {
  AudioInfo info;
  info.path = path;
  info.sample_rate = sf.info.samplerate;
  info.channels = sf.info.channels;
  info.frames = sf.info.frames;
  info.format = major_name(sf.info.format) + " " + subtype_name(sf.info.format);
  return info;
}

}  // namespace

AudioInfo probe_audio(const std::string& path) {
  SndFile sf;
  open_checked(path, sf);
  return to_info(path, sf);
}

namespace {

std::vector<float> decode_opened(const std::string& path, SndFile& sf, AudioInfo* info_out) {
  check_truncation(path, sf);
  const AudioInfo info = to_info(path, sf);
  if (info_out) *info_out = info;

  const int ch = sf.info.channels;
  const int subtype = sf.info.format & SF_FORMAT_SUBMASK;
  // 16-bit (and 8-bit) PCM: q/32767 as openSMILE scales it (features.md §2). Wider integers
  // use the same convention at their own width; float data is taken as it is.
  const bool as_short = subtype == SF_FORMAT_PCM_16 || subtype == SF_FORMAT_PCM_S8 || subtype == SF_FORMAT_PCM_U8;
  const bool as_int = subtype == SF_FORMAT_PCM_24 || subtype == SF_FORMAT_PCM_32;
  if (!as_short && !as_int) sf_command(sf.f, SFC_SET_NORM_FLOAT, nullptr, SF_TRUE);

  constexpr sf_count_t kChunk = 8192;
  std::vector<short> s16;
  std::vector<int> s32;
  std::vector<float> f32;
  std::vector<float> mono;
  mono.reserve(static_cast<std::size_t>(info.frames));
  sf_count_t pos = 0;
  for (;;) {
    sf_count_t got = 0;
    if (as_short) {
      s16.resize(static_cast<std::size_t>(kChunk * ch));
      got = sf_readf_short(sf.f, s16.data(), kChunk);
      f32.resize(s16.size());
      for (sf_count_t i = 0; i < got * ch; ++i) f32[i] = static_cast<float>(s16[i]) / 32767.0f;
    } else if (as_int) {
      s32.resize(static_cast<std::size_t>(kChunk * ch));
      got = sf_readf_int(sf.f, s32.data(), kChunk);
      f32.resize(s32.size());
      for (sf_count_t i = 0; i < got * ch; ++i)
        f32[i] = static_cast<float>(static_cast<double>(s32[i]) / 2147483647.0);
    } else {
      f32.resize(static_cast<std::size_t>(kChunk * ch));
      got = sf_readf_float(sf.f, f32.data(), kChunk);
    }
    if (got <= 0) break;
    for (sf_count_t i = 0; i < got; ++i) {
      double sum = 0.0;
      for (int c = 0; c < ch; ++c) {
        const float v = f32[static_cast<std::size_t>(i * ch + c)];
        if (!std::isfinite(v))
          throw AudioError(path + ": sample " + std::to_string(pos + i) + " (channel " + std::to_string(c) +
                           ") is " + (std::isnan(v) ? "NaN" : "infinite"));
        // Float audio is −1…1 by convention; a little above (hot masters) is taken as it is, but
        // values far beyond are not audio (and overflowed the resampler to ±Inf: the fuzzer).
        if (std::abs(v) > kMaxFloatSample)
          throw AudioError(path + ": sample " + std::to_string(pos + i) + " (channel " + std::to_string(c) +
                           ") is " + std::to_string(v) + "; float audio must be within ±" +
                           std::to_string(static_cast<int>(kMaxFloatSample)) + " (24 dB above full scale)");
        sum += v;
      }
      mono.push_back(static_cast<float>(sum / ch));
    }
    pos += got;
  }
  if (sf_error(sf.f) != SF_ERR_NO_ERROR)
    throw AudioError(path + ": read error after " + std::to_string(pos) + " frames: " + sf_strerror(sf.f));
  if (pos < info.frames)
    throw AudioError(path + ": truncated: the header declares " + std::to_string(info.frames) +
                     " sample frames, only " + std::to_string(pos) + " could be read");
  if (mono.empty()) throw AudioError(path + ": contains no audio samples");

  if (info.sample_rate == kSampleRateHz) return mono;
  Resampler rs(info.sample_rate);
  std::vector<float> out;
  out.reserve(static_cast<std::size_t>(double(mono.size()) * kSampleRateHz / info.sample_rate) + 64);
  rs.process(mono.data(), mono.size(), out);
  rs.flush(out);
  if (out.empty())  // e.g. 1 sample at 44.1 kHz (the fuzzer found it): nothing at 16 kHz
    throw AudioError(path + ": too short: " + std::to_string(mono.size()) + " sample(s) at " +
                     std::to_string(info.sample_rate) + " Hz give no sample at 16 kHz");
  return out;
}

}  // namespace

std::vector<float> load_audio(const std::string& path, AudioInfo* info_out) {
  SndFile sf;
  open_checked(path, sf);
  return decode_opened(path, sf, info_out);
}

std::vector<float> load_audio_memory(const void* data, std::size_t size, const std::string& label,
                                     AudioInfo* info_out) {
  if (size == 0) throw AudioError(label + ": empty file (0 bytes)");
  const auto* bytes = static_cast<const unsigned char*>(data);
  const std::string why = riff_problem(size, [&](std::uint64_t off, std::uint64_t n, unsigned char* out) {
    const std::uint64_t k = off >= size ? 0 : std::min<std::uint64_t>(n, size - off);
    if (k > 0) std::memcpy(out, bytes + off, static_cast<std::size_t>(k));
    return k;
  });
  if (!why.empty()) throw AudioError(label + ": malformed WAV file: " + why);
  MemoryFile mf{bytes, static_cast<sf_count_t>(size), 0};
  SF_VIRTUAL_IO io{mem_length, mem_seek, mem_read, mem_write, mem_tell};
  SndFile sf;
  sf.f = sf_open_virtual(&io, SFM_READ, &sf.info, &mf);
  check_opened(label, sf);
  return decode_opened(label, sf, info_out);
}

struct Resampler::Impl {
  soxr_t soxr = nullptr;
  ~Impl() {
    if (soxr) soxr_delete(soxr);
  }
};

Resampler::Resampler(int input_rate_hz) : in_rate_(input_rate_hz), impl_(std::make_unique<Impl>()) {
  if (input_rate_hz < kMinInputRateHz || input_rate_hz > kMaxInputRateHz)
    throw AudioError("resampler: input rate " + std::to_string(input_rate_hz) + " Hz; must be " +
                     std::to_string(kMinInputRateHz) + "-" + std::to_string(kMaxInputRateHz) + " Hz");
  if (input_rate_hz == kSampleRateHz) return;
  soxr_error_t err = nullptr;
  const soxr_io_spec_t io = soxr_io_spec(SOXR_FLOAT32_I, SOXR_FLOAT32_I);
  const soxr_quality_spec_t q = soxr_quality_spec(SOXR_VHQ, 0);
  const soxr_runtime_spec_t rt = soxr_runtime_spec(1);
  impl_->soxr = soxr_create(input_rate_hz, kSampleRateHz, 1, &err, &io, &q, &rt);
  if (err || !impl_->soxr) throw AudioError(std::string("resampler: ") + (err ? err : "soxr_create failed"));
}

Resampler::~Resampler() = default;

void Resampler::process(const float* in, std::size_t n, std::vector<float>& out) {
  if (!impl_->soxr) {
    out.insert(out.end(), in, in + n);
    return;
  }
  std::size_t done_in = 0;
  while (done_in < n) {
    const std::size_t cap = (n - done_in) * kSampleRateHz / in_rate_ + 256;
    const std::size_t old = out.size();
    out.resize(old + cap);
    std::size_t idone = 0, odone = 0;
    soxr_error_t err = soxr_process(impl_->soxr, in + done_in, n - done_in, &idone, out.data() + old, cap, &odone);
    if (err) throw AudioError(std::string("resampler: ") + err);
    out.resize(old + odone);
    done_in += idone;
    if (idone == 0 && odone == 0) break;
  }
}

void Resampler::flush(std::vector<float>& out) {
  if (!impl_->soxr) return;
  for (;;) {
    const std::size_t cap = 4096;
    const std::size_t old = out.size();
    out.resize(old + cap);
    std::size_t odone = 0;
    soxr_error_t err = soxr_process(impl_->soxr, nullptr, 0, nullptr, out.data() + old, cap, &odone);
    if (err) throw AudioError(std::string("resampler: ") + err);
    out.resize(old + odone);
    if (odone == 0) break;
  }
}

}  // namespace behave::features
