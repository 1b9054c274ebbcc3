// The stream library's option tables (schema.hpp): how windows are cut and combined, how each is
// run, and the causal post-processing. Each table's paths are relative to where the daemon's
// configuration mounts it ("inference", "smoothing"); the reference is docs/configuration.md.
// Thread safety: the tables are built once and immutable.
#pragma once

#include "behave/core/behaviour_source.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/schema.hpp"

namespace behave::core {

// hop_frames, lookahead_ms (stored as L = ceil(ms·30/1000) frames), weights.
const schema::Schema<WindowOptions>& window_schema();
// stochastic, seed.
const schema::Schema<InferenceOptions>& inference_schema();
// mode; head, gaze, eyebrows, mouth, face: {filter, cutoff_hz, …}; blink: {enabled, …}.
const schema::Schema<CausalSmoothing>& smoothing_schema();

// L for a look-ahead in milliseconds, ceil(ms·30/1000), and back: floor(L·1000/30), which gives L
// again (so a configuration written back reads 500 for 500 ms, 66 for 50 ms: both mean 2 frames).
int lookahead_frames_of_ms(int ms);
int lookahead_ms_of_frames(int frames);

}  // namespace behave::core
