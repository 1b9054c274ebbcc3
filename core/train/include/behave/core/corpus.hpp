// A training corpus: pairs NAME.wav + NAME.csv (OpenFace 2.x FeatureExtraction output) in one
// directory, plus an optional corpus.json (model.md §11). Reading computes the 27 features
// of each WAV with features/, places the OpenFace rows on the 30 fps grid, marks invalid
// frames, cuts 120-frame windows every 9 frames, splits by file and fits the min-max
// normalisation on the training frames.
// Thread safety: load_corpus() is reentrant; the result is a plain value.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "behave/core/behaviour.hpp"

namespace behave::core {


class CorpusError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct CorpusOptions {
  int window_frames = kWindowFrames;
  int hop_frames = 9;                // train_hop_frames
  double min_confidence = 0.8;
  int max_invalid_frames_per_window = 0;
  double max_length_mismatch_s = 0.5;
  double val_fraction = 0.2;
  std::uint64_t seed = 1;            // the split hash
  bool skip_bad_files = false;       // errors in one file become warnings and skip it
  std::string cache_dir;             // feature cache; empty = no cache
  // A row must lie within this of its grid time k/30 (k = round(30·timestamp)). OpenFace
  // writes timestamps with 3 decimals, so on-grid rows are within 0.5 ms; 29.97 or 25 fps
  // rows drift past 1 ms within a second. (|t − k/30| ≤ 1/60 s always holds after rounding.)
  double max_timestamp_offset_s = 0.001;
};

// Why a frame is invalid (model.md §11); counted per reason.
enum class InvalidReason : int {
  missing_row = 0,     // grid frame without an OpenFace row
  no_success,          // success = 0
  low_confidence,      // confidence < min_confidence
  non_finite,          // NaN or Inf in a used column, or a value beyond float range (|v| > 3.4e38)
  au_range,            // an AU outside [0, 5]
  pose_range,          // |pose| > π
  gaze_norm,           // a gaze vector's norm outside [0.9, 1.1]
  count
};
const char* invalid_reason_name(InvalidReason r);

struct CorpusFile {
  std::string name;                 // NAME
  std::string speaker;              // from corpus.json, else empty
  bool validation = false;
  bool explicit_split = false;      // the split came from corpus.json
  double audio_s = 0.0;             // duration of NAME.wav
  double csv_s = 0.0;               // last timestamp + 1/30 s
  std::vector<std::array<float, kNumInputs>> x;     // raw features, one per grid frame
  std::vector<std::array<float, kNumOutputs>> y;   // raw OpenFace values (0 where invalid)
  std::vector<std::uint8_t> valid;                  // 1 = valid frame
  std::array<std::int64_t, static_cast<int>(InvalidReason::count)> invalid{};  // per reason
};

struct Window {
  int file = 0;   // index into Corpus::files
  int start = 0;  // first frame
};

// max > min always: a channel that is constant on the training frames gets max = min + 1
// (scale 1) and a warning, so (x − min)/(max − min) never divides by zero.
struct MinMax {
  double min = 0.0, max = 1.0;
};

struct Corpus {
  std::string name, description, licence;
  std::string openface_version;
  std::vector<CorpusFile> files;
  std::vector<Window> train, val;
  std::int64_t windows_dropped = 0;
  std::int64_t files_skipped = 0;   // unpaired or (with skip_bad_files) bad files
  std::int64_t files_unpaired = 0;  // of which unpaired
  std::int64_t files_bad = 0;       // of which bad (skip_bad_files)
  std::int64_t cache_hits = 0;      // files whose features came from the cache
  std::string split_hash;           // hex digest of the split (which file went where)
  std::vector<std::string> warnings;
  // Min-max scaling fitted on the frames of the kept training windows.
  std::array<MinMax, kNumInputs> input_range{};
  std::array<MinMax, kNumOutputs> output_range{};
  double hours() const;
  std::int64_t frames() const;
  // Invalid frames per reason, summed over the files.
  std::array<std::int64_t, static_cast<int>(InvalidReason::count)> invalid_frames() const;
  // The report of model.md §11: files, speakers, hours, frames, invalid frames per reason,
  // windows kept and dropped; several lines, no trailing newline.
  std::string summary() const;
};

// Progress callback: (files done, files total, current file name), called once per paired
// file before it is read.
using CorpusProgress = std::function<void(int, int, const std::string&)>;

// Reads the corpus in `dir` (model.md §11). Throws CorpusError with a message naming the file
// (and line, column) and the problem; per-file problems become warnings with skip_bad_files.
//
// corpus.json (optional; every key optional, unknown keys and wrongly typed values are errors):
//   {"name": "...", "description": "...", "licence": "...", "openface_version": "2.2.0",
//    "files": {"NAME": {"speaker": "s1", "split": "train" | "val"}}}
// A "files" entry without a matching pair is a warning. name defaults to the directory name.
//
// Rules beyond model.md:
// - Files: NAME.wav / NAME.csv, extensions in any case; a name with two .wav or two .csv files
//   is a per-file error. Files are in byte order of NAME; windows are per file, in order.
// - Each invalid frame counts under one reason, the first that applies in InvalidReason order.
//   success must be 0 or 1 (NaN counts as non_finite); face_id a non-negative integer.
// - Length: the CSV lasts (k_last + 1)/30 s. A difference above 1/30 s (more than grid
//   quantisation) warns; above max_length_mismatch_s it is an error. The file keeps
//   min(feature frames, k_last + 1) frames.
// - Split: the unit is the speaker where known, else the file (if every file has the same
//   speaker, the file, with a warning). A unit goes to validation iff
//   u = splitmix64(FNV-1a-64(seed as 8 little-endian bytes, "speaker\n" + speaker or
//   "file\n" + NAME)) / 2^64 < val_fraction. Files with an explicit split keep it; the other
//   files of the same speaker follow it. With at least 2 files and val_fraction > 0, if no file
//   is in training the hashed unit with the largest u moves there, then if none is in validation
//   the hashed unit with the smallest u moves there (unless that would empty training).
//   split_hash = FNV-1a-64 hex of the "NAME\0train|val\n" list.
// - Cache: cache_dir/<FNV-1a-64 of extractor name, version, WAV size and FNV-1a-64 of the WAV
//   bytes>.features, holding the 27 raw features and the audio duration behind a checksum;
//   a file that fails any check is recomputed and rewritten, with a warning.
Corpus load_corpus(const std::string& dir, const CorpusOptions& options, const CorpusProgress& progress = {});

// corpus.json on its own, from its text (load_corpus reads it this way; so does the fuzzer).
struct CorpusFileMeta {
  std::string speaker;
  std::string split;  // "", "train" or "val"
};
struct CorpusDescription {
  std::string name, description, licence, openface_version;
  std::map<std::string, CorpusFileMeta> files;
};
// Throws CorpusError naming `label`, the JSON path and the problem.
CorpusDescription parse_corpus_json(const std::string& text, const std::string& label);

// One OpenFace CSV on its own (no audio), placed on the 30 fps grid with the same parsing and
// validity rules as the corpus (model.md §11): `behave evaluate` reads real and generated
// behaviour with it. Frames 0 … k_last; grid frames without a row are invalid (missing_row).
struct BehaviourTrack {
  std::string name;                                 // file stem
  double csv_s = 0.0;                               // last timestamp + 1/30 s
  std::vector<std::array<float, kNumOutputs>> y;   // raw values, 0 where invalid
  std::vector<std::uint8_t> valid;
  std::array<std::int64_t, static_cast<int>(InvalidReason::count)> invalid{};
  std::string first_non_finite;  // "path:line: column C" of the first non_finite cell, else empty
  std::vector<std::string> warnings;
};
// Throws CorpusError naming the file, line and column of any structural problem (missing
// columns, off-grid timestamps with the file's own rate, duplicate rows, …).
BehaviourTrack read_behaviour_csv(const std::string& path, const CorpusOptions& options = {});
// The same for CSV text in memory; messages and BehaviourTrack::name use `label` as the path.
BehaviourTrack parse_behaviour_csv(std::string_view text, const std::string& label,
                                   const CorpusOptions& options = {});

}  // namespace behave::core
