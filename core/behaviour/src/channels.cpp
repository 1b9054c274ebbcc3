#include "behave/core/channels.hpp"

namespace behave::core {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr Channel gz(std::string_view n) { return {n, Group::gaze, "unit", -1.0, 1.0}; }
constexpr Channel ga(std::string_view n) { return {n, Group::gaze, "rad", -kPi, kPi}; }
constexpr Channel hd(std::string_view n) { return {n, Group::head, "rad", -kPi, kPi}; }
constexpr Channel au(std::string_view n) { return {n, Group::au, "0-5", 0.0, 5.0}; }
}  // namespace

const std::array<Channel, kNumOutputs>& output_channels() {
  static constexpr std::array<Channel, kNumOutputs> table = {
      gz("gaze_0_x"), gz("gaze_0_y"), gz("gaze_0_z"), gz("gaze_1_x"), gz("gaze_1_y"), gz("gaze_1_z"),
      ga("gaze_angle_x"), ga("gaze_angle_y"),
      hd("pose_Rx"), hd("pose_Ry"), hd("pose_Rz"),
      au("AU01_r"), au("AU02_r"), au("AU04_r"), au("AU05_r"), au("AU06_r"), au("AU07_r"),
      au("AU09_r"), au("AU10_r"), au("AU12_r"), au("AU14_r"), au("AU15_r"), au("AU17_r"),
      au("AU20_r"), au("AU23_r"), au("AU25_r"), au("AU26_r"), au("AU45_r")};
  return table;
}

BehaviourVec neutral_values() {
  BehaviourVec v{};
  v[2] = -1.0f;  // gaze_0_z
  v[5] = -1.0f;  // gaze_1_z
  return v;
}

std::optional<std::size_t> output_index(std::string_view name) {
  const auto& t = output_channels();
  for (std::size_t i = 0; i < t.size(); ++i)
    if (t[i].name == name) return i;
  return std::nullopt;
}

std::string_view group_name(Group g) {
  switch (g) {
    case Group::gaze: return "gaze";
    case Group::head: return "head";
    case Group::au: return "au";
  }
  return "?";
}

}  // namespace behave::core
