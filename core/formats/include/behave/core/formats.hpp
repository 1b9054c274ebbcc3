// Writers for the behaviour output formats of protocols.md, byte-exact:
//   §2.2  JSON `hello` / `frame` / `end` messages (and the JSON-lines output of `behave generate`),
//   §4.1  Greta "OpenFace2 Output Stream Reader" ZeroMQ `HEADER:` / `DATA:` strings,
//   §4.2  Greta's 32-column "AU Parser" CSV, resampled to 25 fps centre times,
//   §5    the 53-column OpenFace 2.x CSV subset at 30 fps.
//
// Values (BehaviourFrame::v) are in channels.hpp order (0–5 gaze vectors, 6–7 gaze angles,
// 8–10 pose_R, 11–27 AU*_r) and OpenFace units. Every writer applies the same canonicalisation
// (§1.1/§1.2): AU_r clamped to [0, 5], each gaze vector renormalised to unit length (a zero-length
// vector becomes the neutral (0,0,−1)), angles and head rotation passed through.
// A non-finite value anywhere is refused with std::invalid_argument naming the channel and frame.
//
// Number formatting is C-locale, never prints an exponent, NaN/Inf or a negative zero:
//   - fixed-point (§4.1, §4.2, §5): exactly `decimals` digits, "-0.000" → "0.000";
//   - JSON (§2.2): rounded to `decimals` digits, then trailing zeros dropped keeping at least one
//     digit after the point (0.5 → "0.5", 0 → "0.0", 10 → "10.0"), −0 → "0.0".
// Rounding is round-half-even on the exact binary value of the double (glibc printf), e.g. 0.0005
// (binary 0.000500000000000000010…) → "0.001".
//
// Thread safety: pure functions, safe from any thread.
#pragma once

#include <array>
#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "behave/core/channels.hpp"

namespace behave::core {

// Canonicalises a frame (see above); `frame_label` is used in the exception message.
// Throws std::invalid_argument on a non-finite value.
std::array<double, kNumOutputs> canonical_values(const std::array<float, kNumOutputs>& v,
                                                 std::uint64_t frame_label);

// Number formatting helpers (exposed for tests and other writers). Both throw
// std::invalid_argument on non-finite input; decimals in [0, 9].
std::string format_fixed(double x, int decimals);
std::string format_json_number(double x, int decimals);

// ---- §2.2 JSON messages (compact, one line, no trailing newline) ----

struct HelloInfo {
  std::string daemon = "behaved/0.1.0";
  std::string model;            // ≤ 64 chars, else std::invalid_argument
  double fps = 30;              // printed as an integer when integral
  double latency_s = 0;         // rounded to 3 decimals
  std::string stream_id = "mic";
  std::uint64_t epoch = 1;
  bool active = true;
  std::string source = "mic";   // mic / ws / udp / file …
  std::uint32_t sample_rate = 16000;
  // Conversation streams (conversation.hpp): the stream's role ("agent", "partner") and the id of
  // its partner, in "stream"; printed only when set.
  std::string role, partner;
  // Members appended to the hello object as they are (`"key":value,…`, valid JSON), e.g. the
  // conversation's "style"; empty: none.
  std::string extra;
};

struct EndInfo {
  std::string stream = "mic";
  std::uint64_t epoch = 1;
  std::uint64_t frames = 0;
  double duration_s = 0;        // rounded to 6 decimals
  std::string reason = "stop";  // stop, idle, disconnect, gap, device_lost, shutdown
};

std::string hello_json(const HelloInfo& h);
// `t` = (seq + 0.5)/fps rounded to 6 decimals; AUs 3 decimals, head/gaze/gaze_angle 4.
std::string frame_json(const BehaviourFrame& f, double fps = 30);
std::string end_json(const EndInfo& e);

// What a frame of a conversation stream adds: its mode, and members appended as they are
// (`"key":value,…`, valid JSON: the style in effect when it changed). Both empty: frame_json(f).
struct FrameMeta {
  std::string mode;
  std::string extra;
};
std::string frame_json(const BehaviourFrame& f, const FrameMeta& meta, double fps = 30);

// JSON lines of `behave generate`: hello, one frame line per element, end; each ends with '\n'.
// The hello uses `hello` (fps forced to 30); the end gets frames = frames.size().
void write_jsonl(std::ostream& os, const std::vector<BehaviourFrame>& frames, const HelloInfo& hello,
                 const EndInfo& end);
// Convenience: stream "generate", epoch 1, source "file", reason "stop".
void write_jsonl(std::ostream& os, const std::vector<BehaviourFrame>& frames,
                 const std::string& model_name, double duration_s, double latency_s = 0,
                 std::uint32_t sample_rate = 16000);

// ---- §4.1 Greta ZeroMQ strings (single-part, no trailing newline) ----

// The 53 names of §4.1, comma separated, no prefix and no newline.
const std::string& openface_columns();
// "HEADER:" + openface_columns().
std::string greta_zmq_header();
// "DATA:" + values; publisher_frame counts DATA messages from 1, timestamp (frame−1)/30.
// AU*_c: 1 always, or with au_c_threshold 1 iff the (clamped) AU_r ≥ 1.0.
std::string greta_zmq_data(std::uint64_t publisher_frame, const std::array<float, kNumOutputs>& v,
                           bool au_c_threshold = false);

// ---- §4.2 Greta 25 fps CSV ----

// The 32-name header line (no newline).
const std::string& greta_csv_columns();
// Header + one row per 25 fps centre time (j + 0.5)/25 lying in [first centre, last centre] of the
// input (frame seq k sits at (k + 0.5)/30), linearly interpolated between the two enclosing input
// frames (gaps in seq are interpolated across), gaze vectors renormalised after interpolation.
// Input seq must be strictly increasing (std::invalid_argument otherwise). An empty input writes
// the header only. LF endings, no BOM, no blank line. N frames from seq 0 give
// floor((5·(2N−1)/6 − 1)/2) + 1 rows, e.g. 90 frames (3 s) → 75 rows, 0.020 … 2.980.
void write_greta_csv(std::ostream& os, const std::vector<BehaviourFrame>& frames);

// The same file written as the frames arrive, for recorders of live streams: each row comes out
// as soon as the two frames that enclose its time are known, so memory stays bounded. The header,
// then the pushes' and finish()'s rows, equal write_greta_csv of all the frames, byte for byte.
class GretaCsvWriter {
 public:
  // Appends the rows that frame f completes. seq strictly increasing, values finite
  // (std::invalid_argument otherwise; nothing is appended then).
  void push(const BehaviourFrame& f, std::string& out);
  // After the last frame: the row at its own centre time, if there is one.
  void finish(std::string& out);

 private:
  bool have_ = false;
  std::uint64_t seq_ = 0, next_row_ = 0;  // the last frame, the next 25 fps row
  std::array<double, kNumOutputs> last_{};
};

// ---- §5 OpenFace 2.x CSV ----

// Header = openface_columns(); one row per frame: frame = seq + 1, timestamp = (seq + 0.5)/30
// (3 decimals), face_id 0, confidence 1.00, success 1, pose_T* 0.0, AU_c 0/1 (1 iff AU_r ≥ 1.0
// with au_c_threshold, the default; else all 1). LF endings.
void write_openface_csv(std::ostream& os, const std::vector<BehaviourFrame>& frames,
                        bool au_c_threshold = true);
// One row of that file, with its '\n' (for writers that append frame by frame).
std::string openface_csv_row(const BehaviourFrame& frame, bool au_c_threshold = true);

}  // namespace behave::core
