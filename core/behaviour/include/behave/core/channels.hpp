// The 28 behaviour channels the models output, in OpenFace 2.x names and order (model.md §1),
// their groups, units and the range of values OpenFace can produce.
// Thread safety: immutable tables, safe from any thread.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>

#include "behave/core/behaviour.hpp"

namespace behave::core {

enum class Group { gaze, head, au };

struct Channel {
  std::string_view name;
  Group group;
  std::string_view unit;
  double min;  // the range OpenFace produces (gaze vectors are unit vectors, AUs 0–5)
  double max;
};

// Indices 0–7 gaze, 8–10 head, 11–27 AUs.
const std::array<Channel, kNumOutputs>& output_channels();
std::optional<std::size_t> output_index(std::string_view name);
std::string_view group_name(Group g);

}  // namespace behave::core
