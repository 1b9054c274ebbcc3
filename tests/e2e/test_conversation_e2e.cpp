// The conversation layer through the real behaved on loopback: an agent and a partner ingest
// stream (a recorded dialogue: two espeak-ng voices taking turns, tests/data/dialogue_*.wav)
// give the frames `behave generate --partner` gives offline; the style control message changes
// a live stream, bad ones get errors and change nothing. Every wait has a deadline.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <thread>

#include <nlohmann/json.hpp>

#include "behave/features/audio.hpp"
#include "daemon.hpp"
#include "process.hpp"
#include "wav.hpp"
#include "ws_client.hpp"

using namespace behave::test;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const std::string kBundle = std::string(BEHAVE_SOURCE_DIR) + "/models/default";

std::string config(std::uint16_t http, const json& extra = json::object()) {
  json c = {{"model", "rules"},
            {"http", {{"port", http}, {"web_root", "web"}}},
            {"greta", {{"zmq", {{"enabled", false}}}}},
            {"source", {{"mode", "none"}}},
            {"ws", {{"send_queue", 4000}}},
            // The frames of audio sent faster than real time leave on the 30 fps clock; the
            // tests have what they check by then and do not wait for it at SIGTERM.
            {"shutdown", {{"drain_s", 0}}}};
  c.merge_patch(extra);
  return c.dump(2);
}

std::vector<json> read_until(WsClient& ws, double timeout_s, const std::function<bool(const json&)>& stop) {
  std::vector<json> out;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto left = std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    const auto m = ws.read(std::max(0.01, left));
    if (!m) break;
    out.push_back(json::parse(*m));
    if (stop(out.back())) break;
  }
  return out;
}

json start_msg(const std::string& id, const json& extra = json::object()) {
  json s = {{"type", "start"}, {"sample_rate", 16000}, {"format", "s16le"}, {"stream", id}};
  s.merge_patch(extra);
  return s;
}

void send_pcm(WsClient& ws, const std::vector<float>& x, std::size_t from, std::size_t n) {
  std::vector<std::int16_t> pcm(n);
  for (std::size_t j = 0; j < n; ++j) pcm[j] = static_cast<std::int16_t>(std::lrint(x[from + j] * 32767.0f));
  ASSERT_TRUE(ws.send_binary(pcm.data(), n * 2)) << ws.error();
}

// The first `seconds` of the dialogue, agent and partner, written where the offline tool reads them.
struct Dialogue {
  std::vector<float> agent, partner;
  std::string agent_path, partner_path, dir;
};
Dialogue dialogue(double seconds) {
  Dialogue d;
  d.agent = behave::features::load_audio(data_path("dialogue_agent.wav"));
  d.partner = behave::features::load_audio(data_path("dialogue_partner.wav"));
  const auto n = static_cast<std::size_t>(seconds * 16000);
  d.agent.resize(std::min(n, d.agent.size()));
  d.partner.resize(std::min(n, d.partner.size()));
  d.dir = temp_dir("conversation_e2e");
  d.agent_path = d.dir + "/agent.wav";
  d.partner_path = d.dir + "/partner.wav";
  write_audio(d.agent_path, d.agent, 16000, 1, 0x010002);  // SF_FORMAT_WAV | SF_FORMAT_PCM_16
  write_audio(d.partner_path, d.partner, 16000, 1, 0x010002);
  return d;
}

// The dialogue through the daemon: partner "user" and agent "agent" (naming it) on two ingest
// connections, their 20 ms chunks interleaved at `pace`× real time; returns the agent's frame
// messages and the partner offset the daemon logged.
std::vector<json> live_dialogue(std::uint16_t http, const Dialogue& d, Daemon& daemon, double pace, long& offset) {
  WsClient user, agent;
  EXPECT_TRUE(user.connect(http, "/v1/ingest?stream=user")) << user.error();
  EXPECT_TRUE(agent.connect(http, "/v1/ingest?stream=agent")) << agent.error();
  EXPECT_TRUE(user.send_text(start_msg("user", {{"role", "partner"}}).dump()));
  const json uh = json::parse(user.read(5).value_or("{}"));
  EXPECT_EQ(uh.value("type", ""), "hello") << uh.dump();
  EXPECT_EQ(uh["stream"].value("role", ""), "partner");
  EXPECT_TRUE(agent.send_text(start_msg("agent", {{"partner", "user"}}).dump()));
  const json ah = json::parse(agent.read(5).value_or("{}"));
  EXPECT_EQ(ah.value("type", ""), "hello") << ah.dump();
  EXPECT_EQ(ah["stream"].value("role", ""), "agent");
  EXPECT_EQ(ah["stream"].value("partner", ""), "user");
  EXPECT_TRUE(ah.contains("style")) << ah.dump();
  const std::size_t n = std::min(d.agent.size(), d.partner.size());
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < n; i += 320) {
    const std::size_t k = std::min<std::size_t>(320, n - i);
    send_pcm(user, d.partner, i, k);
    send_pcm(agent, d.agent, i, k);
    std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                           std::chrono::duration<double>((i + k) / 16000.0 / pace)));
  }
  EXPECT_TRUE(user.send_text(R"({"type":"stop"})"));
  EXPECT_TRUE(agent.send_text(R"({"type":"stop"})"));
  std::vector<json> frames;
  for (auto& m : read_until(agent, 60, [](const json& m) { return m["type"] == "end"; }))
    if (m["type"] == "frame") frames.push_back(std::move(m));
  // The partner's connection: its hello came, no frames (not published), its end.
  const auto back = read_until(user, 20, [](const json& m) { return m["type"] == "end"; });
  for (const auto& m : back) EXPECT_NE(m["type"], "frame") << "a partner's frames are not published";
  EXPECT_TRUE(!back.empty() && back.back()["type"] == "end");
  std::smatch sm;
  const std::string log = daemon.log();
  offset = 0;
  if (std::regex_search(log, sm, std::regex("listens to partner user \\(its audio (-?[0-9]+) frames earlier\\)")))
    offset = std::stol(sm[1]);
  else
    ADD_FAILURE() << "no partner link in the log:\n" << log;
  return frames;
}

std::vector<json> offline_dialogue(const std::string& model_args, const Dialogue& d, long offset) {
  std::vector<std::string> args;
  if (model_args == "rules") args = {"rules", d.agent_path};
  else args = {"generate", d.agent_path, "-m", model_args};
  for (const std::string& a : std::vector<std::string>{"--partner", d.partner_path, "--format", "jsonl", "-q", "-o"}) args.push_back(a);
  args.push_back(d.dir + "/offline.jsonl");
  args.push_back("--partner-offset-s");
  args.push_back(std::to_string(offset / 30.0));
  const RunResult r = run_program("behave", args, 300);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::vector<json> frames;
  std::ifstream in(d.dir + "/offline.jsonl");
  for (std::string l; std::getline(in, l);) {
    const json j = json::parse(l);
    if (j["type"] == "frame") frames.push_back(j);
  }
  return frames;
}

void expect_same(const std::vector<json>& live, const std::vector<json>& offline) {
  ASSERT_EQ(live.size(), offline.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < live.size(); ++i)
    if (live[i] != offline[i] && differ++ < 3) ADD_FAILURE() << "frame " << i << ":\n live    " << live[i] << "\n offline " << offline[i];
  EXPECT_EQ(differ, 0u) << "frames that differ, of " << live.size();
}

// The first 13 s: the agent's first turn (0.5-6.9 s), the partner's (7.2-11.5 s), the agent
// again from 11.8 s. Sent in real time, as microphones and a TTS would.
TEST(ConversationE2E, AgentAndPartnerStreamsGiveTheOfflineDialogueFrames) {
  const Dialogue d = dialogue(13.0);
  const std::uint16_t http = free_port();
  Daemon daemon(config(http, {{"model", kBundle}}));
  long offset = 0;
  const auto live = live_dialogue(http, d, daemon, 1.0, offset);
  EXPECT_EQ(live.size(), 13u * 30u);
  EXPECT_LE(std::abs(offset), 3) << "both streams started together (their first audio within 100 ms)";
  const auto offline = offline_dialogue(kBundle, d, offset);
  expect_same(live, offline);
  // The modes: speaking in the agent's turn, listening in the partner's, within 300 ms of its onset.
  auto mode_at = [&](double t) { return live.at(static_cast<std::size_t>(t * 30)).value("mode", ""); };
  EXPECT_EQ(mode_at(3.0), "speaking");
  EXPECT_EQ(mode_at(9.0), "listening");
  EXPECT_EQ(mode_at(12.8), "speaking");
  std::size_t first_listening = 0;
  for (std::size_t k = 0; k < live.size() && !first_listening; ++k)
    if (live[k].value("mode", "") == "listening") first_listening = k;
  // The partner's first voiced sound in the recording.
  std::size_t onset = 0;
  for (std::size_t i = 0; i + 160 < d.partner.size() && !onset; i += 160) {
    double e = 0;
    for (std::size_t j = 0; j < 160; ++j) e += d.partner[i + j] * d.partner[i + j];
    if (std::sqrt(e / 160) > 0.02) onset = i;
  }
  ASSERT_GT(onset, 0u);
  // On the agent's clock: the partner's frame p is the agent's frame p − offset.
  const double partner_onset = onset / 16000.0 - offset / 30.0;
  EXPECT_GE(first_listening / 30.0, partner_onset - 0.05);
  EXPECT_LE(first_listening / 30.0, partner_onset + 0.300) << "listening within 300 ms of the partner's onset";
  // The bundled model's mouth does not follow the partner's voice: the listening mouth AUs stay
  // in the neutral band (≤ 0.5) once the 300 ms crossfade is over.
  for (std::size_t k = first_listening + 9; k < live.size() && live[k].value("mode", "") == "listening"; ++k)
    for (int a : {7, 9, 10, 11, 12, 13, 14, 15}) EXPECT_LE(live[k]["au"][a].get<double>(), 0.5) << "frame " << k << " AU " << a;
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(), 0) << daemon.log();
  fs::remove_all(d.dir);
}

// The rules teacher, the whole dialogue at 4× real time (the daemon computes ahead of the clock;
// the agent's frames wait for the partner's voice, never without it).
TEST(ConversationE2E, TheRulesTeacherGivesTheOfflineDialogueFramesFasterThanRealTime) {
  const Dialogue d = dialogue(27.0);
  const std::uint16_t http = free_port();
  Daemon daemon(config(http));
  long offset = 0;
  const auto live = live_dialogue(http, d, daemon, 4.0, offset);
  const auto offline = offline_dialogue("rules", d, offset);
  expect_same(live, offline);
  std::size_t listening = 0;
  for (const auto& f : live) listening += f.value("mode", "") == "listening";
  EXPECT_GT(listening, live.size() / 4) << "the partner speaks about 10 of the 27 s";
  EXPECT_EQ(daemon.log().find("came too late"), std::string::npos) << daemon.log();
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(), 0) << daemon.log();
  fs::remove_all(d.dir);
}

// The configured partner: the daemon's own audio source (here the partner's recording standing
// in for the interlocutor's microphone, stream "mic") is conversation.partner and listed in
// conversation.partner_streams; an agent stream that names no partner listens to it. Its face is
// not published, and the agent's mouth stays closed while it listens.
TEST(ConversationE2E, TheConfiguredPartnerIsTheDaemonsMicrophoneSource) {
  const Dialogue d = dialogue(13.0);
  const std::uint16_t http = free_port();
  Daemon daemon(config(http, {{"source", {{"mode", "file"}, {"file", {{"path", d.partner_path}, {"loop", false}, {"paced", true}}}}},
                              {"conversation", {{"partner", "mic"}, {"partner_streams", {"mic"}}}}}));
  WsClient mic, agent;
  ASSERT_TRUE(mic.connect(http, "/v1/frames?stream=mic"));
  const json mh = json::parse(mic.read(5).value_or("{}"));
  EXPECT_EQ(mh["stream"].value("role", ""), "partner") << mh.dump();
  ASSERT_TRUE(agent.connect(http, "/v1/ingest?stream=agent"));
  ASSERT_TRUE(agent.send_text(start_msg("agent").dump()));
  const json ah = json::parse(agent.read(5).value_or("{}"));
  EXPECT_EQ(ah["stream"].value("partner", ""), "mic") << ah.dump();
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < d.agent.size(); i += 320) {
    const std::size_t k = std::min<std::size_t>(320, d.agent.size() - i);
    send_pcm(agent, d.agent, i, k);
    std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                           std::chrono::duration<double>((i + k) / 16000.0)));
  }
  ASSERT_TRUE(agent.send_text(R"({"type":"stop"})"));
  std::vector<json> frames;
  for (auto& m : read_until(agent, 30, [](const json& m) { return m["type"] == "end"; }))
    if (m["type"] == "frame") frames.push_back(std::move(m));
  ASSERT_EQ(frames.size(), 13u * 30u);
  EXPECT_EQ(frames[3 * 30].value("mode", ""), "speaking");
  EXPECT_EQ(frames[9 * 30].value("mode", ""), "listening");
  std::size_t listening = 0;
  for (std::size_t k = 9; k < frames.size(); ++k) {
    bool settled = true;
    for (std::size_t j = k - 9; j <= k; ++j) settled = settled && frames[j].value("mode", "") == "listening";
    if (!settled) continue;
    ++listening;
    // AU10, AU14, AU15, AU17, AU20, AU23, AU25, AU26: in the neutral band (≤ 0.5) while listening.
    for (int a : {7, 9, 10, 11, 12, 13, 14, 15}) EXPECT_LE(frames[k]["au"][a].get<double>(), 0.5) << "frame " << k << " AU " << a;
  }
  EXPECT_GT(listening, 90u);
  // The partner's face was never published: its subscriber got the hello and nothing more.
  const auto more = read_until(mic, 0.5, [](const json&) { return false; });
  for (const auto& m : more) EXPECT_NE(m["type"], "frame");
  EXPECT_NE(daemon.log().find("stream agent epoch 1: listens to partner mic"), std::string::npos) << daemon.log();
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(), 0) << daemon.log();
  fs::remove_all(d.dir);
}

// A TTS agent between utterances: "continuous" keeps its face alive (the daemon fills its audio
// with silence, ws.ingest_idle_s does not end it) so it listens while the partner speaks; a
// partner that asks ("publish") gets a face of its own too.
TEST(ConversationE2E, AContinuousAgentListensBetweenUtterancesAndAPartnerThatAsksIsPublished) {
  const std::uint16_t http = free_port();
  Daemon daemon(config(http, {{"ws", {{"ingest_idle_s", 2.0}}}}));  // the agent is silent twice as long
  const auto speech = behave::features::load_audio(std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav");
  WsClient user, agent, user_face;
  ASSERT_TRUE(user.connect(http, "/v1/ingest?stream=user"));
  ASSERT_TRUE(user.send_text(start_msg("user", {{"role", "partner"}, {"publish", true}}).dump()));
  const json user_hello = json::parse(user.read(5).value_or("{}"));
  ASSERT_EQ(user_hello.value("type", ""), "hello");
  ASSERT_TRUE(user_face.connect(http, "/v1/frames?stream=user"));
  ASSERT_TRUE(agent.connect(http, "/v1/ingest?stream=agent"));
  ASSERT_TRUE(agent.send_text(start_msg("agent", {{"partner", "user"}, {"continuous", true}}).dump()));
  const json hello = json::parse(agent.read(5).value_or("{}"));
  ASSERT_EQ(hello.value("type", ""), "hello") << hello.dump();
  EXPECT_NEAR(hello.value("latency_s", 0.0), user_hello.value("latency_s", 0.0) + 0.25, 0.0015) << "D + the fill's 250 ms";
  const auto t0 = std::chrono::steady_clock::now();
  auto at = [&](double s) {
    std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s)));
  };
  // The agent says 1 s, then nothing for 4 s; the partner speaks from 1.5 s to 4.5 s.
  for (std::size_t i = 0; i < 16000; i += 320) {
    send_pcm(agent, speech, i, 320);
    at((i + 320) / 16000.0);
  }
  at(1.5);
  for (std::size_t i = 0; i < 48000; i += 320) {
    send_pcm(user, speech, 16000 + i, 320);
    at(1.5 + (i + 320) / 16000.0);
  }
  ASSERT_TRUE(user.send_text(R"({"type":"stop"})"));
  at(5.0);
  ASSERT_TRUE(agent.send_text(R"({"type":"stop"})"));
  std::vector<json> frames;
  std::string reason;
  for (auto& m : read_until(agent, 20, [](const json& m) { return m["type"] == "end"; })) {
    if (m["type"] == "frame") frames.push_back(m);
    if (m["type"] == "end") reason = m.value("reason", "");
  }
  EXPECT_EQ(reason, "stop") << "not ended as idle: a continuous stream lives without audio";
  // Frames for the whole 5 s (the silence filled up to the clock, less at most 250 ms).
  EXPECT_GE(frames.size(), static_cast<std::size_t>(4.6 * 30));
  EXPECT_LE(frames.size(), static_cast<std::size_t>(5.1 * 30));
  std::size_t listening = 0;
  for (std::size_t k = static_cast<std::size_t>(2.0 * 30); k < std::min<std::size_t>(frames.size(), 4 * 30); ++k)
    listening += frames[k].value("mode", "") == "listening";
  EXPECT_GT(listening, 50u) << "the agent listens while the partner speaks between its utterances\n" << daemon.log();
  // The partner's own face.
  std::size_t partner_frames = 0;
  for (auto& m : read_until(user_face, 10, [](const json& m) { return m["type"] == "end"; })) partner_frames += m["type"] == "frame";
  EXPECT_EQ(partner_frames, 90u) << "3 s of the partner's speech";
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(), 0) << daemon.log();
}

json expect_error(WsClient& ws, const std::string& code) {
  for (auto m = ws.read(5); m; m = ws.read(5)) {
    const json j = json::parse(*m);
    if (j["type"] == "error") {
      EXPECT_EQ(j.value("code", ""), code) << j.dump();
      return j;
    }
  }
  ADD_FAILURE() << "no error " << code;
  return {};
}

// A live {"type":"style"}: acknowledged with the style in effect, it reaches every frame within
// 300 ms (head gain 0: the head is still, exactly); bad ones get bad_style and change nothing.
TEST(ConversationE2E, TheStyleMessageChangesALiveStreamAndBadOnesChangeNothing) {
  const std::uint16_t http = free_port();
  Daemon daemon(config(http));
  const auto speech = behave::features::load_audio(std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav");
  WsClient ws, viewer, user;
  std::vector<json> frames;
  // Reads the agent's connection until `stop`, keeping its frames.
  auto next = [&](const std::function<bool(const json&)>& stop) {
    for (auto m = ws.read(30); m; m = ws.read(30)) {
      json j = json::parse(*m);
      if (j["type"] == "frame") frames.push_back(j);
      if (stop(j)) return j;
    }
    ADD_FAILURE() << "no message came";
    return json::object();
  };
  auto error = [&](const std::string& code) {
    const json e = next([](const json& m) { return m["type"] == "error"; });
    EXPECT_EQ(e.value("code", ""), code) << e.dump();
    return e.value("message", "");
  };
  auto frames_up_to = [&](std::size_t n) { next([&](const json&) { return frames.size() >= n; }); };
  ASSERT_TRUE(ws.connect(http, "/v1/ingest?stream=agent"));
  // A bad style at start: refused, named.
  ASSERT_TRUE(ws.send_text(start_msg("agent", {{"style", {{"spc", 9}}}}).dump()));
  EXPECT_NE(error("bad_start").find("style.spc = 9: must be a number -1 to 1"), std::string::npos);
  ASSERT_TRUE(ws.send_text(start_msg("agent", {{"style", {{"spc", 0.5}}}}).dump()));
  const json hello = json::parse(ws.read(5).value_or("{}"));
  ASSERT_EQ(hello.value("type", ""), "hello") << hello.dump();
  EXPECT_EQ(hello["style"]["spc"], 0.5);
  send_pcm(ws, speech, 0, 16000);
  frames_up_to(20);
  ASSERT_TRUE(ws.send_text(R"({"type":"style","head":0})"));
  const json ack = next([](const json& m) { return m["type"] == "style"; });
  ASSERT_EQ(ack["type"], "style") << ack.dump();
  EXPECT_EQ(ack["stream"], "agent");
  EXPECT_EQ(ack["style"]["head"], 0);
  EXPECT_EQ(ack["style"]["spc"], 0.5) << "the fields not named keep their values";
  send_pcm(ws, speech, 16000, 16000);
  frames_up_to(45);
  // Bad messages: each an error naming the field; nothing changes.
  ASSERT_TRUE(ws.send_text(R"({"type":"style","spc":5})"));
  EXPECT_NE(error("bad_style").find("style.spc = 5"), std::string::npos);
  ASSERT_TRUE(ws.send_text(R"({"type":"style","speed":1})"));
  EXPECT_NE(error("bad_style").find("style.speed: unknown style field"), std::string::npos);
  ASSERT_TRUE(ws.send_text(R"({"type":"style","mouth":"loud"})"));
  error("bad_style");
  ASSERT_TRUE(ws.send_text(R"({"type":"style","stream":"other","mouth":1})"));
  error("bad_style");
  send_pcm(ws, speech, 32000, 16000);
  frames_up_to(75);
  // A subscriber (the viewer) styles the stream it watches.
  ASSERT_TRUE(viewer.connect(http, "/v1/frames?stream=agent"));
  ASSERT_TRUE(viewer.send_text(R"({"type":"style","mouth":0})"));
  const auto v = read_until(viewer, 10, [](const json& m) { return m["type"] == "style" || m["type"] == "error"; });
  ASSERT_FALSE(v.empty());
  EXPECT_EQ(v.back()["type"], "style") << v.back().dump();
  EXPECT_EQ(v.back()["style"]["mouth"], 0);
  EXPECT_EQ(v.back()["style"]["head"], 0);
  // A partner has no face to style.
  ASSERT_TRUE(user.connect(http, "/v1/ingest?stream=user"));
  ASSERT_TRUE(user.send_text(start_msg("user", {{"role", "partner"}}).dump()));
  (void)user.read(5);
  // A viewer that follows "auto" follows the newest ingest stream with a face: the agent, not
  // the partner that started after it.
  WsClient follower;
  ASSERT_TRUE(follower.connect(http, "/v1/frames"));
  const json fh = json::parse(follower.read(5).value_or("{}"));
  EXPECT_EQ(fh["stream"].value("id", ""), "agent") << fh.dump();
  ASSERT_TRUE(user.send_text(R"({"type":"style","head":1})"));
  const auto u = read_until(user, 5, [](const json& m) { return m["type"] == "error"; });
  ASSERT_FALSE(u.empty());
  EXPECT_EQ(u.back().value("code", ""), "not_agent") << u.back().dump();
  ASSERT_TRUE(user.send_text(R"({"type":"stop"})"));
  send_pcm(ws, speech, 48000, 16000 * 2);
  ASSERT_TRUE(ws.send_text(R"({"type":"stop"})"));
  next([](const json& m) { return m["type"] == "end"; });
  ASSERT_EQ(frames.size(), 150u);
  // The style carried by frames: at the start (spc 0.5), where head 0 took effect, where mouth 0
  // did; from 300 ms after each, the group is at neutral, exactly.
  std::vector<std::size_t> styled;
  for (std::size_t k = 0; k < frames.size(); ++k)
    if (frames[k].contains("style")) styled.push_back(k);
  ASSERT_EQ(styled.size(), 3u) << "the bad messages changed nothing";
  EXPECT_EQ(styled[0], 0u);
  EXPECT_EQ(frames[styled[0]]["style"]["head"], 1);
  EXPECT_EQ(frames[styled[1]]["style"]["head"], 0);
  EXPECT_EQ(frames[styled[2]]["style"]["mouth"], 0);
  EXPECT_EQ(frames[styled[2]]["style"]["spc"], 0.5);
  for (std::size_t k = styled[1] + 9; k < frames.size(); ++k)
    for (const auto& h : frames[k]["head"]) ASSERT_EQ(h.get<double>(), 0.0) << "frame " << k;
  for (std::size_t k = 0; k < styled[1]; ++k) EXPECT_NE(frames[k]["head"][0].get<double>(), 0.0) << "frame " << k;
  for (std::size_t k = styled[2] + 9; k < frames.size(); ++k)
    for (int a : {7, 9, 10, 11, 12, 13, 14, 15}) ASSERT_EQ(frames[k]["au"][a].get<double>(), 0.0) << "frame " << k << " AU " << a;
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(), 0) << daemon.log();
}

// Bad conversation fields at start: each refused with bad_start, the connection still usable.
TEST(ConversationE2E, BadConversationFieldsAtStartAreRefused) {
  const std::uint16_t http = free_port();
  Daemon daemon(config(http));
  WsClient ws;
  ASSERT_TRUE(ws.connect(http, "/v1/ingest"));
  for (const auto& [extra, want] : std::vector<std::pair<json, std::string>>{
           {{{"role", "listener"}}, "role must be \"agent\" or \"partner\""},
           {{{"partner", "bad id"}}, "partner must be a stream id"},
           {{{"partner", "me"}}, "is this stream"},
           {{{"role", "partner"}, {"partner", "x"}}, "a partner stream has no partner"},
           {{{"publish", true}}, "only a partner stream"},
           {{{"role", "partner"}, {"style", {{"spc", 0}}}}, "a partner stream has no face to style"},
           {{{"style", 3}}, "style must be an object"},
           {{{"style", {{"fld", -2}}}}, "style.fld = -2"},
           {{{"continuous", 1}}, "continuous must be true or false"},
           {{{"role", "partner"}, {"continuous", true}}, "only an agent's face lives between utterances"}}) {
    ASSERT_TRUE(ws.send_text(start_msg("me", extra).dump()));
    const json e = expect_error(ws, "bad_start");
    EXPECT_NE(e.value("message", "").find(want), std::string::npos) << e.dump();
  }
  ASSERT_TRUE(ws.send_text(start_msg("me").dump()));
  EXPECT_EQ(json::parse(ws.read(5).value_or("{}")).value("type", ""), "hello");
  ASSERT_TRUE(ws.send_text(R"({"type":"stop"})"));
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(), 0) << daemon.log();
}

}  // namespace
