#include <gtest/gtest.h>

#include "behave/core/channels.hpp"

using namespace behave::core;

TEST(Channels, TwentyEightOutputsInOpenFaceOrder) {
  const auto& t = output_channels();
  ASSERT_EQ(t.size(), 28u);
  EXPECT_EQ(t[0].name, "gaze_0_x");
  EXPECT_EQ(t[7].name, "gaze_angle_y");
  EXPECT_EQ(t[8].name, "pose_Rx");
  EXPECT_EQ(t[10].name, "pose_Rz");
  EXPECT_EQ(t[11].name, "AU01_r");
  EXPECT_EQ(t[27].name, "AU45_r");
  std::size_t g = 0, h = 0, a = 0;
  for (const auto& c : t) (c.group == Group::gaze ? g : c.group == Group::head ? h : a)++;
  EXPECT_EQ(g, kNumGaze);
  EXPECT_EQ(h, kNumHead);
  EXPECT_EQ(a, kNumAu);
  // Groups are contiguous: gaze, head, AU (the decoders' concatenation order).
  for (std::size_t i = 1; i < t.size(); ++i) EXPECT_LE(int(t[i - 1].group), int(t[i].group));
}

TEST(Channels, LookupByName) {
  EXPECT_EQ(output_index("AU26_r"), 26u);
  EXPECT_EQ(output_index("pose_Ry"), 9u);
  EXPECT_FALSE(output_index("AU28_r").has_value());
  EXPECT_EQ(group_name(Group::head), "head");
}
