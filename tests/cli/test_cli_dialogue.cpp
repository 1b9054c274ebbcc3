// `behave rules` and `behave generate` over a recorded dialogue (--partner), as a researcher runs
// them: the mode column, the summary, the style, and every bad combination a clear usage error.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "process.hpp"
#include "wav.hpp"

using namespace behave::test;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::string kAgent = data_path("dialogue_agent.wav"), kPartner = data_path("dialogue_partner.wav");
const std::string kBundle = std::string(BEHAVE_SOURCE_DIR) + "/models/default";

std::vector<std::string> lines(const std::string& p) {
  std::ifstream in(p);
  std::vector<std::string> v;
  for (std::string l; std::getline(in, l);) v.push_back(l);
  return v;
}

TEST(CliDialogue, RulesWithAPartnerWriteTheModeColumnAndSummariseTheDialogue) {
  const std::string dir = temp_dir("cli_dialogue");
  const RunResult r = run_program("behave", {"rules", kAgent, "--partner", kPartner, "-o", dir + "/d.csv"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("with partner"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("modes       speaking"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("back-channels"), std::string::npos) << r.out;
  const auto l = lines(dir + "/d.csv");
  ASSERT_EQ(l.size(), 1u + 808u);  // floor(26.936 s · 30) frames
  EXPECT_EQ(l[0].substr(l[0].size() - 5), ",mode");
  std::map<std::string, int> modes;
  for (std::size_t k = 1; k < l.size(); ++k) ++modes[l[k].substr(l[k].rfind(',') + 1)];
  EXPECT_EQ(modes.size(), 3u) << "speaking, listening and idle";
  // The partner speaks 7.2-11.5 s and 17.4-23.1 s of the 26.9 s: about 10 s of listening.
  EXPECT_NEAR(modes["listening"] / 30.0, 10.0, 1.5);
  EXPECT_NEAR(modes["speaking"] / 30.0, 14.5, 2.0);
  // The same command again: the same file (deterministic for a seed); another seed differs.
  ASSERT_EQ(run_program("behave", {"rules", kAgent, "--partner", kPartner, "-o", dir + "/e.csv", "-q"}).exit_code, 0);
  EXPECT_EQ(lines(dir + "/e.csv"), l);
  ASSERT_EQ(run_program("behave", {"rules", kAgent, "--partner", kPartner, "-o", dir + "/f.csv", "-q", "--seed", "2"}).exit_code, 0);
  EXPECT_NE(lines(dir + "/f.csv"), l);
  fs::remove_all(dir);
}

TEST(CliDialogue, GenerateWithAPartnerWritesModesAndTheStyleInJsonLines) {
  const std::string dir = temp_dir("cli_dialogue_gen");
  const RunResult r = run_program("behave", {"generate", kAgent, "--partner", kPartner, "-m", kBundle, "--format", "jsonl", "--style",
                                             "spc=0.5,head=0.8", "-o", dir + "/d.jsonl"},
                                  300);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto l = lines(dir + "/d.jsonl");
  ASSERT_EQ(l.size(), 810u);
  const json hello = json::parse(l[0]);
  EXPECT_EQ(hello["stream"]["role"], "agent");
  EXPECT_EQ(hello["style"]["spc"], 0.5);
  EXPECT_EQ(hello["style"]["head"], 0.8);
  const json first = json::parse(l[1]);
  EXPECT_EQ(first["style"]["head"], 0.8);
  std::size_t listening = 0, with_style = 0;
  for (std::size_t k = 1; k + 1 < l.size(); ++k) {
    const json f = json::parse(l[k]);
    ASSERT_TRUE(f.contains("mode")) << l[k];
    listening += f["mode"] == "listening";
    with_style += f.contains("style");
  }
  EXPECT_GT(listening, 250u);
  EXPECT_EQ(with_style, 1u) << "the style is announced where it starts";
  EXPECT_EQ(json::parse(l.back())["type"], "end");
  fs::remove_all(dir);
}

TEST(CliDialogue, BadDialogueOptionsAreUsageErrorsThatSayWhy) {
  const std::string dir = temp_dir("cli_dialogue_bad");
  auto expect = [&](const std::vector<std::string>& args, int code, const std::string& want) {
    const RunResult r = run_program("behave", args, 120);
    EXPECT_EQ(r.exit_code, code) << r.err;
    EXPECT_NE(r.err.find(want), std::string::npos) << "wanted \"" << want << "\" in: " << r.err;
  };
  expect({"rules", kAgent, "--style", "spc=3", "-o", dir + "/x.csv"}, 2, "--style.spc = 3.0: must be a number -1 to 1");
  expect({"rules", kAgent, "--style", "speed=1", "-o", dir + "/x.csv"}, 2, "--style.speed: unknown style field");
  expect({"rules", kAgent, "--style", "spc", "-o", dir + "/x.csv"}, 2, "expected name=value");
  expect({"rules", kAgent, "--style", "spc=0.1,spc=0.2", "-o", dir + "/x.csv"}, 2, "given twice");
  expect({"rules", kAgent, "--style", "{\"head\": -1}", "-o", dir + "/x.csv"}, 2, "--style.head = -1");
  expect({"rules", kAgent, kPartner, "--partner", kPartner, "-o", dir}, 2, "take one agent recording");
  expect({"rules", kAgent, "--partner", dir + "/missing.wav", "-o", dir + "/x.csv"}, 1, "missing.wav");
  expect({"generate", kAgent, "-m", kBundle, "--partner", kPartner, "--smoothing", "paper", "-o", dir + "/x.csv"}, 2,
         "--smoothing paper filters the whole file afterwards");
  const RunResult h = run_program("behave", {"rules", "--help"});
  for (const char* s : {"--partner", "--partner-offset-s", "--style", "--modes"}) EXPECT_NE(h.out.find(s), std::string::npos) << s;
  fs::remove_all(dir);
}

}  // namespace
