// End-to-end test of the live viewer (web/, served at GET / by behaved): the real daemon with the
// file source looped, and headless Chromium driven over the Chrome DevTools Protocol with the
// project's WebSocket client. The page must show frames moving the face without any console
// message, survive a daemon restart (reconnect with backoff), and leave a screenshot in the build
// directory. A second test plays a recorded dialogue (the agent ingested, the partner the file
// source): the mode indicator follows the turns, the Style sliders set the agent's style through
// the daemon, and its screenshot (viewer-dialogue.png in the build directory) is docs/viewer.png.
// Every wait has a deadline; Chromium and the daemons are killed on every path (RAII).
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon.hpp"
#include "wav.hpp"
#include "ws_client.hpp"

using namespace behave::test;
using nlohmann::json;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

const char* const kChromium = "/usr/bin/chromium";

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

struct Ports {
  std::uint16_t http = free_port(), zmq = free_port();
};

// The daemon as the README runs it for the viewer: rule-based model, the bundled speech looped in
// real time (stream "mic", source "file").
std::string config(const Ports& p) {
  const json c = {
      {"model", "rules"},
      {"http", {{"port", p.http}, {"web_root", "web"}}},
      {"greta", {{"zmq", {{"endpoint", "tcp://127.0.0.1:" + std::to_string(p.zmq)}}}}},
      {"source",
       {{"mode", "file"},
        {"file", {{"path", "models/samples/libri_sense_and_sensibility.wav"}, {"loop", true}, {"paced", true}}}}}};
  return c.dump(2);
}

// Headless Chromium with a DevTools port chosen by the browser (read from its stderr). Runs in its
// own process group, which the destructor kills (the browser's helpers included) and reaps.
class Chromium {
 public:
  Chromium() {
    dir_ = temp_dir("chromium");
    const std::string log = dir_ + "/stderr.log";
    std::vector<std::string> args = {kChromium,
                                     "--headless",
                                     "--no-sandbox",
                                     "--disable-gpu",
                                     "--no-first-run",
                                     "--no-default-browser-check",
                                     "--disable-extensions",
                                     "--disable-background-networking",
                                     "--disable-component-update",
                                     "--disable-sync",
                                     "--disable-default-apps",
                                     "--mute-audio",
                                     "--hide-scrollbars",
                                     "--window-size=1280,800",
                                     "--remote-debugging-port=0",
                                     "--user-data-dir=" + dir_ + "/profile",
                                     "about:blank"};
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      ::setpgid(0, 0);
      const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd >= 0) {
        ::dup2(fd, 2);
        ::dup2(fd, 1);
      }
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(kChromium, argv.data());
      _exit(127);
    }
    ::setpgid(pid_, pid_);  // also from the parent: no race with the kill below
    const std::regex listening(R"(DevTools listening on ws://127\.0\.0\.1:(\d+)/)");
    const auto t0 = Clock::now();
    while (seconds_since(t0) < 20) {
      std::smatch m;
      const std::string text = read_file(log);
      if (std::regex_search(text, m, listening)) {
        port_ = static_cast<std::uint16_t>(std::stoi(m[1]));
        return;
      }
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error("chromium exited at start:\n" + text);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill_all();
    throw std::runtime_error("chromium did not print its DevTools address within 20 s:\n" + read_file(log));
  }
  ~Chromium() {
    kill_all();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  Chromium(const Chromium&) = delete;
  Chromium& operator=(const Chromium&) = delete;

  std::uint16_t port() const { return port_; }
  std::string log() const { return read_file(dir_ + "/stderr.log"); }

 private:
  void kill_all() {
    if (pid_ <= 0) return;
    ::kill(-pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }
  std::string dir_;
  pid_t pid_ = -1;
  std::uint16_t port_ = 0;
};

// One page target over CDP: commands by id, events kept (console, exceptions, log entries).
class Cdp {
 public:
  Cdp(std::uint16_t devtools_port) {
    // The page Chromium opened (about:blank); its webSocketDebuggerUrl is ws://127.0.0.1:PORT/devtools/page/ID.
    std::string path;
    const auto t0 = Clock::now();
    while (path.empty() && seconds_since(t0) < 10) {
      const auto r = http_get(devtools_port, "/json/list");
      if (r.status == 200) {
        for (const auto& t : json::parse(r.body, nullptr, false)) {
          if (t.is_object() && t.value("type", "") == "page" && t.contains("webSocketDebuggerUrl")) {
            const std::string url = t["webSocketDebuggerUrl"];
            const auto slash = url.find('/', std::string("ws://").size());
            if (slash != std::string::npos) path = url.substr(slash);
            break;
          }
        }
      }
      if (path.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (path.empty()) throw std::runtime_error("no page target in /json/list");
    if (!ws_.connect(devtools_port, path)) throw std::runtime_error("CDP connect: " + ws_.error());
  }

  // Sends a command and waits for its reply; events read meanwhile are kept.
  json call(const std::string& method, const json& params = json::object(), double timeout_s = 10) {
    const int id = ++next_id_;
    if (!ws_.send_text(json{{"id", id}, {"method", method}, {"params", params}}.dump()))
      throw std::runtime_error(method + ": send failed: " + ws_.error());
    const auto t0 = Clock::now();
    while (seconds_since(t0) < timeout_s) {
      const auto m = ws_.read(std::max(0.01, timeout_s - seconds_since(t0)));
      if (!m) break;
      json j = json::parse(*m, nullptr, false);
      if (!j.is_object()) continue;
      if (j.contains("method")) {
        events_.push_back(std::move(j));
        continue;
      }
      if (j.value("id", 0) != id) continue;
      if (j.contains("error")) throw std::runtime_error(method + ": " + j["error"].dump());
      return j.value("result", json::object());
    }
    throw std::runtime_error(method + ": no reply within the timeout");
  }

  // Evaluates an expression in the page and returns its value (by value; exceptions are errors).
  json eval(const std::string& expression) {
    const json r = call("Runtime.evaluate", {{"expression", expression}, {"returnByValue", true}});
    if (r.contains("exceptionDetails")) throw std::runtime_error("evaluate " + expression + ": " + r["exceptionDetails"].dump());
    return r["result"].value("value", json());
  }

  // Polls `expression` every 100 ms until `ok(value)` or the deadline; returns the last value.
  // An evaluation that throws (e.g. while the page is still loading) counts as "not yet".
  json wait_for(const std::string& expression, const std::function<bool(const json&)>& ok, double timeout_s) {
    const auto t0 = Clock::now();
    json v;
    while (true) {
      try {
        v = eval(expression);
      } catch (const std::exception&) {
        if (seconds_since(t0) > timeout_s) throw;
        v = json();
      }
      if ((!v.is_null() && ok(v)) || seconds_since(t0) > timeout_s) return v;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }

  // The console messages, exceptions and browser log entries collected so far.
  std::vector<json> console_events() const {
    std::vector<json> out;
    for (const auto& e : events_) {
      const std::string m = e.value("method", "");
      if (m == "Runtime.consoleAPICalled" || m == "Runtime.exceptionThrown" || m == "Log.entryAdded") out.push_back(e);
    }
    return out;
  }
  void clear_events() { events_.clear(); }

 private:
  WsClient ws_;
  int next_id_ = 0;
  std::vector<json> events_;
};

std::string dump_events(const std::vector<json>& ev) {
  std::string s;
  for (const auto& e : ev) s += e.dump().substr(0, 600) + "\n";
  return s;
}

std::string base64_decode(const std::string& in) {
  static const std::string abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve(in.size() * 3 / 4);
  std::uint32_t acc = 0;
  int bits = 0;
  for (const char c : in) {
    if (c == '=') break;
    const auto p = abc.find(c);
    if (p == std::string::npos) continue;
    acc = (acc << 6) | static_cast<std::uint32_t>(p);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xFF));
    }
  }
  return out;
}

std::uint32_t be32(const std::string& s, std::size_t off) {
  return (static_cast<std::uint32_t>(static_cast<unsigned char>(s[off])) << 24) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(s[off + 1])) << 16) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(s[off + 2])) << 8) |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[off + 3]));
}

long frames_of(const json& v) { return v.is_number() ? v.get<long>() : 0; }

// The attributes of the face elements that the frames drive.
const char* const kFaceAttributes = R"JS(JSON.stringify((() => {
  const a = (id, name) => { const e = document.getElementById(id); return e ? e.getAttribute(name) : null; };
  return {
    mouth: a('mouth', 'd'),
    head: a('head', 'transform') + ' ' + a('features', 'transform'),
    brows: a('brow-left', 'd') + ' ' + a('brow-right', 'd'),
    eyes: [a('pupil-left', 'cx'), a('pupil-left', 'cy'), a('pupil-right', 'cx'), a('lid-left', 'd')].join(' '),
  };
})()))JS";

// The page's set-up for a screenshot: events on, 1280×800, the light scheme.
void prepare_page(Cdp& page) {
  page.call("Runtime.enable");
  page.call("Log.enable");
  page.call("Page.enable");
  page.call("Emulation.setDeviceMetricsOverride",
            {{"width", 1280}, {"height", 800}, {"deviceScaleFactor", 1}, {"mobile", false}});
  page.call("Emulation.setEmulatedMedia", {{"features", json::array({{{"name", "prefers-color-scheme"}, {"value", "light"}}})}});
}

}  // namespace

TEST(ViewerE2E, ThePageShowsTheStreamMovesTheFaceAndReconnectsAfterARestart) {
  ASSERT_TRUE(fs::exists(kChromium)) << kChromium << " is not installed (scripts/setup.sh installs it)";
  const auto t_start = Clock::now();
  const Ports ports;
  std::optional<Daemon> daemon;
  daemon.emplace(config(ports));
  Chromium chromium;
  Cdp page(chromium.port());
  prepare_page(page);
  page.call("Page.navigate", {{"url", "http://127.0.0.1:" + std::to_string(ports.http) + "/"}});
  const std::string url = "http://127.0.0.1:" + std::to_string(ports.http) + "/";
  EXPECT_EQ(page.wait_for("location.href === '" + url + "' && document.readyState === 'complete'",
                          [](const json& v) { return v == true; }, 10),
            true);

  // Frames arrive: the page counts them once it has its hello and 30 frames.
  const std::string frames_expr = "document.body ? Number(document.body.dataset.frames || 0) : 0";
  const long frames = frames_of(page.wait_for(frames_expr, [](const json& v) { return frames_of(v) >= 60; }, 20));
  ASSERT_GE(frames, 60) << "status: " << page.eval("document.getElementById('status-text').textContent")
                        << "\nconsole:\n" << dump_events(page.console_events());
  EXPECT_EQ(page.eval("document.body.dataset.stream"), "mic");
  EXPECT_EQ(page.eval("document.body.dataset.connected"), "true");
  EXPECT_EQ(page.eval("document.getElementById('stream-id').textContent"), "mic");
  EXPECT_NE(page.eval("document.getElementById('stream-source').textContent").get<std::string>().find("file"),
            std::string::npos);
  EXPECT_EQ(page.eval("document.getElementById('stream-model').textContent"), "rules");
  EXPECT_EQ(page.eval("document.getElementById('latency').textContent").get<std::string>().find("ms") != std::string::npos,
            true);
  const std::string fps = page.wait_for("document.getElementById('fps').textContent", [](const json& v) {
    return v.is_string() && v != "—";
  }, 2).get<std::string>();
  EXPECT_GE(std::atoi(fps.c_str()), 20) << fps;  // 30 fps, loosely
  EXPECT_LE(std::atoi(fps.c_str()), 40) << fps;
  // The voice button is offered for the file source (it fetches /v1/audio only when pressed).
  EXPECT_EQ(page.eval("document.getElementById('audio-btn').disabled"), false);

  // The face moves with the frames: the mouth and one of head / brows / eyes change within ~1 s
  // (a few tries: the speech has pauses).
  bool mouth_moved = false, other_moved = false;
  std::string last_a, last_b;
  for (int attempt = 0; attempt < 5 && !(mouth_moved && other_moved); ++attempt) {
    const json a = json::parse(page.eval(kFaceAttributes).get<std::string>());
    std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    const json b = json::parse(page.eval(kFaceAttributes).get<std::string>());
    for (const char* k : {"mouth", "head", "brows", "eyes"}) ASSERT_TRUE(a[k].is_string() && !a[k].get<std::string>().empty()) << k;
    mouth_moved = a["mouth"] != b["mouth"];
    other_moved = a["head"] != b["head"] || a["brows"] != b["brows"] || a["eyes"] != b["eyes"];
    last_a = a.dump();
    last_b = b.dump();
  }
  EXPECT_TRUE(mouth_moved) << last_a << "\n" << last_b;
  EXPECT_TRUE(other_moved) << last_a << "\n" << last_b;
  const long frames_later = frames_of(page.eval(frames_expr));
  EXPECT_GT(frames_later, frames + 20);

  // Let the curves fill their 10 s window (for the screenshot) while the stream keeps flowing.
  page.wait_for(frames_expr, [](const json& v) { return frames_of(v) >= 320; }, 12);

  // Nothing on the console: no console API call, no exception, no browser log entry.
  page.call("Runtime.evaluate", {{"expression", "1"}});  // flush pending events
  const auto quiet = page.console_events();
  EXPECT_TRUE(quiet.empty()) << dump_events(quiet);

  // Screenshot of the live page, for the README.
  const json shot = page.call("Page.captureScreenshot", {{"format", "png"}}, 20);
  const std::string png = base64_decode(shot.value("data", ""));
  ASSERT_GT(png.size(), 24u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(png.substr(12, 4), "IHDR");
  EXPECT_EQ(be32(png, 16), 1280u);
  EXPECT_EQ(be32(png, 20), 800u);
  EXPECT_GT(png.size(), 20'000u);   // a drawn page, not a blank one
  EXPECT_LT(png.size(), 5'000'000u);
  const fs::path out = fs::path(BEHAVE_BIN_DIR) / ".." / "viewer.png";
  std::ofstream(out, std::ios::binary) << png;
  EXPECT_TRUE(fs::exists(out));

  // Restart: the page shows the disconnection, retries with backoff, and frames resume.
  page.clear_events();
  daemon->signal(SIGTERM);
  EXPECT_EQ(daemon->wait(10), 0) << daemon->log();
  daemon.reset();
  const json connected = page.wait_for("document.body.dataset.connected", [](const json& v) { return v == "false"; }, 5);
  EXPECT_EQ(connected, "false");
  const json status = page.wait_for("document.getElementById('status-text').textContent",
                                    [](const json& v) { return v.is_string() && v.get<std::string>().find("retrying in") != std::string::npos; }, 3);
  ASSERT_TRUE(status.is_string()) << status;
  EXPECT_NE(status.get<std::string>().find("disconnected"), std::string::npos) << status;
  EXPECT_NE(status.get<std::string>().find("retrying in"), std::string::npos) << status;
  EXPECT_EQ(page.eval("document.body.dataset.state"), "disconnected");
  const long frames_at_stop = frames_of(page.eval(frames_expr));
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // at least one failed retry
  daemon.emplace(config(ports));
  const long resumed = frames_of(page.wait_for(
      frames_expr, [&](const json& v) { return frames_of(v) >= frames_at_stop + 30; }, 20));
  EXPECT_GE(resumed, frames_at_stop + 30) << "status: " << page.eval("document.getElementById('status-text').textContent");
  EXPECT_EQ(page.eval("document.body.dataset.connected"), "true");
  EXPECT_EQ(page.eval("document.body.dataset.stream"), "mic");

  // While the daemon was down the browser itself logs the refused WebSocket connections (source
  // "network"); the page still writes nothing and throws nothing.
  page.call("Runtime.evaluate", {{"expression", "1"}});
  std::vector<json> unexpected;
  for (const auto& e : page.console_events()) {
    const bool browser_network = e.value("method", "") == "Log.entryAdded" && e["params"]["entry"].value("source", "") == "network" &&
                                 e["params"]["entry"].value("text", "").find("WebSocket connection") != std::string::npos;
    if (!browser_network) unexpected.push_back(e);
  }
  EXPECT_TRUE(unexpected.empty()) << dump_events(unexpected);
  EXPECT_LT(seconds_since(t_start), 60.0);
}

namespace {

// The daemon with a recorded dialogue (tests/data/dialogue_*.wav, make_dialogue.sh): the partner's
// voice is the file source's stream "mic", looped in real time, a partner (no face); an ingest
// stream is an agent that listens to it.
std::string dialogue_config(const Ports& p) {
  const json c = {
      {"model", "rules"},
      {"http", {{"port", p.http}, {"web_root", "web"}}},
      {"greta", {{"zmq", {{"endpoint", "tcp://127.0.0.1:" + std::to_string(p.zmq)}}}}},
      {"source", {{"mode", "file"}, {"file", {{"path", "tests/data/dialogue_partner.wav"}, {"loop", true}, {"paced", true}}}}},
      {"conversation", {{"partner", "mic"}, {"partner_streams", json::array({"mic"})}}},
      {"shutdown", {{"drain_s", 0}}}};
  return c.dump(2);
}

struct Turn {
  std::string who;
  double start = 0, end = 0;
};
std::vector<Turn> dialogue_turns() {
  std::vector<Turn> turns;
  std::ifstream in(data_path("dialogue_turns.txt"));
  for (Turn t; in >> t.who >> t.start >> t.end;) turns.push_back(t);
  return turns;
}

// Sends the agent's voice as ingest stream "agent" in real time (20 ms chunks) on its own thread.
// The partner's file loops from the daemon's start, so the agent's audio is lined up with it: the
// sender sends silence until the daemon logs the link ("its audio N frames earlier": the
// partner's time is the agent's + N/30 s), then from the agent's recording at the partner's
// position (wrapping with the loop), until stop() or max_s. Keeps what comes back (hello, frames).
class AgentSender {
 public:
  AgentSender(std::uint16_t http, const Daemon& daemon, double max_s) : daemon_(daemon) {
    voice_ = read_reference_wav(data_path("dialogue_agent.wav"));
    loop_ = read_reference_wav(data_path("dialogue_partner.wav")).size();
    th_ = std::thread([this, http, max_s] { run(http, max_s); });
  }
  ~AgentSender() {
    stop();
    if (th_.joinable()) th_.join();
  }
  AgentSender(const AgentSender&) = delete;
  AgentSender& operator=(const AgentSender&) = delete;

  void stop() { stop_ = true; }
  void join() {
    stop();
    if (th_.joinable()) th_.join();
  }
  bool aligned() const { return aligned_; }
  // The dialogue's time (s, the partner's file time modulo its length) of the agent's frame time t.
  double dialogue_time(double t) const { return std::fmod(t + static_cast<double>(offset_) / 30.0, static_cast<double>(loop_) / 16000); }
  // The agent's stream time from which it sends the recording (before: silence).
  double voiced_from() const { return static_cast<double>(aligned_at_) / 16000; }
  long offset_frames() const { return offset_; }
  // After join(): the messages received, and what went wrong.
  const std::vector<json>& received() const { return received_; }
  const std::string& error() const { return error_; }

 private:
  void run(std::uint16_t http, double max_s) {
    WsClient ws;
    if (!ws.connect(http, "/v1/ingest?stream=agent")) return fail("connect: " + ws.error());
    if (!ws.send_text(R"({"type":"start","sample_rate":16000,"format":"s16le"})")) return fail("start: " + ws.error());
    const auto hello = ws.read(5);
    if (!hello) return fail("no hello");
    received_.push_back(json::parse(*hello, nullptr, false));
    const std::regex linked(R"(stream agent epoch \d+: listens to partner mic \(its audio (-?\d+) frames earlier\))");
    std::vector<std::int16_t> pcm(320);
    std::size_t sent = 0;
    const auto t0 = Clock::now();
    while (!stop_ && seconds_since(t0) < max_s) {
      if (!aligned_ && sent % 1600 == 0) {  // every 100 ms
        std::smatch m;
        const std::string log = daemon_.log();
        if (std::regex_search(log, m, linked)) {
          offset_ = std::stol(m[1]);
          aligned_at_ = sent;
          aligned_ = true;
        }
      }
      const auto shift = static_cast<std::int64_t>(std::llround(static_cast<double>(offset_) * 16000.0 / 30.0));
      for (std::size_t j = 0; j < pcm.size(); ++j) {
        float x = 0;
        if (aligned_) {
          const auto pos = static_cast<std::int64_t>(sent + j) + shift;
          const auto k = static_cast<std::size_t>(((pos % static_cast<std::int64_t>(loop_)) + static_cast<std::int64_t>(loop_)) %
                                                  static_cast<std::int64_t>(loop_));
          x = k < voice_.size() ? voice_[k] : 0.0f;
        }
        pcm[j] = static_cast<std::int16_t>(std::lrint(x * 32767.0f));
      }
      if (!ws.send_binary(pcm.data(), pcm.size() * 2)) return fail("send: " + ws.error());
      sent += pcm.size();
      std::this_thread::sleep_until(t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(sent / 16000.0)));
    }
    if (!ws.send_text(R"({"type":"stop"})")) return fail("stop: " + ws.error());
    const auto until = Clock::now() + std::chrono::seconds(10);
    while (Clock::now() < until) {
      const auto m = ws.read(std::max(0.01, std::chrono::duration<double>(until - Clock::now()).count()));
      if (!m) break;
      received_.push_back(json::parse(*m, nullptr, false));
      if (received_.back().value("type", "") == "end") return;
    }
    fail("no end within 10 s of the stop");
  }
  void fail(const std::string& why) { error_ = why; }

  const Daemon& daemon_;
  std::vector<float> voice_;
  std::size_t loop_ = 1;
  std::atomic<bool> stop_{false}, aligned_{false};
  std::atomic<long> offset_{0};
  std::atomic<std::size_t> aligned_at_{0};
  std::vector<json> received_;
  std::string error_;
  std::thread th_;
};

// Sets a slider as a user would leave it: the value, then its input and change events.
std::string move_slider(const std::string& field, const std::string& value, const std::string& max = "") {
  return "(() => { const el = document.getElementById('style-" + field + "'); " + (max.empty() ? "" : "el.max = '" + max + "'; ") +
         "el.value = '" + value + "'; el.dispatchEvent(new Event('input', { bubbles: true })); " +
         "el.dispatchEvent(new Event('change', { bubbles: true })); return el.value; })()";
}

json page_style(Cdp& page) {
  const json s = page.eval("document.body.dataset.style || ''");
  return s.is_string() && !s.get<std::string>().empty() ? json::parse(s.get<std::string>(), nullptr, false) : json();
}

}  // namespace

// The conversation on the page: an agent stream that listens to a partner (the recorded
// dialogue), the mode indicator following the turns, the Style card's sliders setting the
// stream's style through the daemon (acknowledged, carried by the frames), a refused value shown.
TEST(ViewerE2E, TheModeFollowsTheDialogueAndTheStyleSlidersSetTheAgentsStyle) {
  ASSERT_TRUE(fs::exists(kChromium)) << kChromium << " is not installed (scripts/setup.sh installs it)";
  const auto t_start = Clock::now();
  const Ports ports;
  Daemon daemon(dialogue_config(ports));
  Chromium chromium;
  Cdp page(chromium.port());
  prepare_page(page);
  // The viewer follows ?stream= (the stream form sets it too).
  const std::string url = "http://127.0.0.1:" + std::to_string(ports.http) + "/?stream=agent";
  page.call("Page.navigate", {{"url", url}});
  EXPECT_EQ(page.wait_for("location.href === '" + url + "' && document.readyState === 'complete'",
                          [](const json& v) { return v == true; }, 10),
            true);

  // Before the agent starts: the hello of an inactive stream, no role: no mode, the card disabled.
  const json waiting = page.wait_for("document.body.dataset.state", [](const json& v) { return v == "waiting"; }, 10);
  EXPECT_EQ(waiting, "waiting") << page.eval("document.getElementById('status-text').textContent");
  EXPECT_EQ(page.eval("document.body.dataset.stream"), "agent");
  EXPECT_EQ(page.eval("document.getElementById('style-fields').disabled"), true);
  EXPECT_EQ(page.eval("document.getElementById('style-reset').disabled"), true);
  EXPECT_EQ(page.eval("document.getElementById('mode-text').textContent"), "—");
  EXPECT_EQ(page.eval("document.body.dataset.mode"), "");
  EXPECT_EQ(page.eval("document.querySelectorAll('#style-fields input[type=range]').length"), 11);

  AgentSender agent(ports.http, daemon, 60);
  const std::string frames_expr = "document.body ? Number(document.body.dataset.frames || 0) : 0";
  const long frames = frames_of(page.wait_for(frames_expr, [](const json& v) { return frames_of(v) >= 30; }, 15));
  ASSERT_GE(frames, 30) << "status: " << page.eval("document.getElementById('status-text').textContent") << "\n" << daemon.log();
  const json enabled = page.wait_for("document.getElementById('style-card').dataset.enabled", [](const json& v) { return v == "true"; }, 5);
  EXPECT_EQ(enabled, "true") << page.eval("document.getElementById('style-note').textContent");
  EXPECT_EQ(page.eval("document.getElementById('style-fields').disabled"), false);
  // The style in effect, from the hello (and the page's query): neutral.
  const json neutral = {{"oac", 0}, {"spc", 0}, {"tmp", 0}, {"fld", 0}, {"pwr", 0}, {"rep", 0},
                        {"head", 1}, {"gaze", 1}, {"eyebrows", 1}, {"mouth", 1}, {"blink", 1}};
  EXPECT_EQ(page_style(page), neutral);
  EXPECT_EQ(page.eval("document.getElementById('style-head').value"), "1");
  const auto t_linked = Clock::now();
  while (!agent.aligned() && seconds_since(t_linked) < 5) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(agent.aligned()) << "no partner link in the log:\n" << daemon.log();

  // A slider: head 0. The daemon acknowledges, the page shows the style in effect, the head stops.
  const auto t_style = Clock::now();
  EXPECT_EQ(page.eval(move_slider("head", "0")), "0");
  const json head0 = page.wait_for("document.body.dataset.style || ''", [](const json& v) {
    const json s = json::parse(v.get<std::string>(), nullptr, false);
    return s.is_object() && s.value("head", -1.0) == 0.0;
  }, 5);
  const double ack_s = seconds_since(t_style);
  EXPECT_EQ(page_style(page).value("head", -1.0), 0.0) << head0;
  EXPECT_EQ(page_style(page).value("gaze", -1.0), 1.0) << "the other fields keep their values";
  EXPECT_EQ(page.eval("document.getElementById('style-head-value').textContent"), "0.00");
  const json still = page.wait_for("document.getElementById('head').getAttribute('transform') + ' ' + "
                                   "document.getElementById('features').getAttribute('transform')",
                                   [](const json& v) { return v == "translate(200.0 225.0) rotate(0.00) translate(0.00 0.00)"; }, 5);
  const double still_s = seconds_since(t_style);
  EXPECT_EQ(still, "translate(200.0 225.0) rotate(0.00) translate(0.00 0.00)") << "the frames with head 0 reach the face";

  // A value the daemon refuses (the slider given a wider range, its own handler sends it): the
  // error is shown on the page, the slider goes back to the value in effect, nothing changes.
  EXPECT_EQ(page.eval(move_slider("head", "5", "5")), "5");
  const json refused = page.wait_for("document.getElementById('style-error').textContent",
                                     [](const json& v) { return v.is_string() && !v.get<std::string>().empty(); }, 5);
  ASSERT_TRUE(refused.is_string()) << refused;
  EXPECT_NE(refused.get<std::string>().find("bad_style"), std::string::npos) << refused;
  EXPECT_NE(refused.get<std::string>().find("style.head = 5"), std::string::npos) << refused;
  EXPECT_EQ(page.eval("getComputedStyle(document.getElementById('style-error')).display"), "block");
  EXPECT_EQ(page.eval("document.getElementById('style-head').value"), "0");
  EXPECT_EQ(page.eval("document.getElementById('style-head').max"), "2");
  EXPECT_EQ(page_style(page).value("head", -1.0), 0.0);

  // Two more (the head back, a wider spatial extent): acknowledged, the error cleared.
  EXPECT_EQ(page.eval(move_slider("head", "1")), "1");
  EXPECT_EQ(page.eval(move_slider("spc", "0.5")), "0.5");
  const json wider = page.wait_for("document.body.dataset.style || ''", [](const json& v) {
    const json s = json::parse(v.get<std::string>(), nullptr, false);
    return s.is_object() && s.value("head", -1.0) == 1.0 && s.value("spc", -1.0) == 0.5;
  }, 5);
  EXPECT_EQ(page_style(page).value("spc", -1.0), 0.5) << wider;
  EXPECT_EQ(page.eval("document.getElementById('style-error').textContent"), "");
  EXPECT_EQ(page.eval("document.getElementById('style-spc-value').textContent"), "+0.50");

  // The mode follows the turns: sampled every 100 ms with the frame's time (the stats' "t · seq",
  // updated at 4 Hz: up to 0.25 s older than the mode), away from the turns' edges (the modes
  // change ~0.1 s after them: hysteresis, the partner's voice taking the turn).
  const auto turns = dialogue_turns();
  ASSERT_EQ(turns.size(), 5u);
  struct Sample {
    double t, d;
    std::string mode;
  };
  std::vector<Sample> in_agent, in_partner;
  std::string shot_png;
  const auto t_modes = Clock::now();
  while (seconds_since(t_modes) < 45 && (in_agent.size() < 10 || in_partner.size() < 10 || shot_png.empty())) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const json s = page.eval("JSON.stringify({ mode: document.body.dataset.mode, text: document.getElementById('mode-text').textContent, "
                             "t: document.getElementById('stream-t').textContent, frames: Number(document.body.dataset.frames || 0) })");
    const json j = json::parse(s.get<std::string>());
    const std::string mode = j["mode"];
    EXPECT_EQ(j["text"].get<std::string>(), mode.empty() ? "—" : mode);
    const double t = std::atof(j["t"].get<std::string>().c_str());
    if (t < agent.voiced_from() + 1.0) continue;  // silence, then the agent's first words
    const double d = agent.dialogue_time(t);
    for (const auto& turn : turns) {
      if (d < turn.start + 0.4 || d > turn.end - 0.5) continue;
      (turn.who == "agent" ? in_agent : in_partner).push_back({t, d, mode});
      // The screenshot for the README: the agent listening, the curves filled (10 s: the second partner turn, usually).
      if (turn.who == "partner" && mode == "listening" && shot_png.empty() && j["frames"].get<long>() >= 320) {
        const json shot = page.call("Page.captureScreenshot", {{"format", "png"}}, 20);
        shot_png = base64_decode(shot.value("data", ""));
        EXPECT_EQ(page.eval("document.body.dataset.mode"), "listening") << "still listening after the screenshot";
      }
    }
  }
  const double modes_s = seconds_since(t_modes);
  EXPECT_GE(in_agent.size(), 10u);
  EXPECT_GE(in_partner.size(), 10u);
  for (const auto& s : in_agent) EXPECT_EQ(s.mode, "speaking") << "agent's turn, frame t " << s.t << " (dialogue " << s.d << " s)";
  for (const auto& s : in_partner) EXPECT_EQ(s.mode, "listening") << "partner's turn, frame t " << s.t << " (dialogue " << s.d << " s)";

  // Nothing on the console.
  page.call("Runtime.evaluate", {{"expression", "1"}});
  const auto quiet = page.console_events();
  EXPECT_TRUE(quiet.empty()) << dump_events(quiet);

  // The screenshot (docs/viewer.png is this one): the sliders, the mode "listening".
  ASSERT_GT(shot_png.size(), 24u) << "no screenshot while listening";
  EXPECT_EQ(shot_png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(be32(shot_png, 16), 1280u);
  EXPECT_EQ(be32(shot_png, 20), 800u);
  EXPECT_GT(shot_png.size(), 20'000u);
  const fs::path out = fs::path(BEHAVE_BIN_DIR) / ".." / "viewer-dialogue.png";
  std::ofstream(out, std::ios::binary) << shot_png;
  EXPECT_TRUE(fs::exists(out));

  // Reset: the neutral style, in one message.
  page.eval("document.getElementById('style-reset').click(), 1");
  const json reset = page.wait_for("document.body.dataset.style || ''", [&](const json& v) {
    return json::parse(v.get<std::string>(), nullptr, false) == neutral;
  }, 5);
  EXPECT_EQ(page_style(page), neutral) << reset;
  EXPECT_EQ(page.eval("document.getElementById('style-spc').value"), "0");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the ingest client gets the frames with it

  // The stream ends: no mode, the card disabled again.
  agent.join();
  EXPECT_EQ(agent.error(), "");
  const json ended = page.wait_for("document.body.dataset.state", [](const json& v) { return v == "waiting"; }, 10);
  EXPECT_EQ(ended, "waiting");
  EXPECT_EQ(page.eval("document.body.dataset.mode"), "");
  EXPECT_EQ(page.eval("document.getElementById('style-fields').disabled"), true);

  // The frames themselves (the ingest client's copy): the style they carry where it changed, and
  // from 9 frames (300 ms) after head 0 took effect, a still head until it came back.
  const auto& got = agent.received();
  ASSERT_FALSE(got.empty());
  EXPECT_EQ(got.front().value("type", ""), "hello");
  EXPECT_EQ(got.front()["stream"].value("role", ""), "agent");
  EXPECT_EQ(got.front()["stream"].value("partner", ""), "mic");
  std::vector<std::size_t> styled;
  std::vector<json> fr;
  for (const auto& m : got)
    if (m.value("type", "") == "frame") {
      if (m.contains("style")) styled.push_back(fr.size());
      fr.push_back(m);
    }
  ASSERT_GE(styled.size(), 3u) << "the start, head 0, head 1 / spc 0.5, the reset";
  EXPECT_EQ(styled[0], 0u);
  EXPECT_EQ(fr[styled[0]]["style"], neutral);
  std::size_t a = fr.size(), b = fr.size();
  for (std::size_t i = 0; i < styled.size(); ++i)
    if (fr[styled[i]]["style"].value("head", -1.0) == 0.0) {
      a = styled[i];
      b = i + 1 < styled.size() ? styled[i + 1] : fr.size();
      break;
    }
  ASSERT_LT(a, fr.size()) << "no frame carries head 0";
  EXPECT_EQ(fr[a]["style"].value("spc", -1.0), 0.0);
  std::string styles;
  for (const auto k : styled) styles += std::to_string(k) + " " + fr[k]["style"].dump() + "\n";
  EXPECT_GT(b, a + 9) << "head 0 lasted until the page showed a still head; frames " << fr.size() << ", styled:\n" << styles;
  for (std::size_t k = a + 9; k < b; ++k)
    for (const auto& h : fr[k]["head"]) ASSERT_EQ(h.get<double>(), 0.0) << "frame " << k << "; styled:\n" << styles;
  bool moved_before = false;
  for (std::size_t k = 0; k < a; ++k) moved_before = moved_before || fr[k]["head"][0].get<double>() != 0.0;
  EXPECT_TRUE(moved_before) << "the head moved before head 0";
  ASSERT_GE(styled.size(), 4u) << styles;
  EXPECT_EQ(fr[styled[styled.size() - 2]]["style"].value("spc", -1.0), 0.5) << styles;
  EXPECT_EQ(fr[styled[styled.size() - 2]]["style"].value("head", -1.0), 1.0) << styles;
  EXPECT_EQ(fr[styled.back()]["style"], neutral) << "the reset; styled:\n" << styles;
  std::size_t with_mode = 0;
  for (const auto& f : fr) with_mode += f.contains("mode");
  EXPECT_EQ(with_mode, fr.size()) << "every frame of an agent stream has its mode";

  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(10), 0) << daemon.log();
  const double total_s = seconds_since(t_start);
  std::printf("[ timings  ] ack %.2f s, still head %.2f s, modes sampled %.1f s (%zu agent, %zu partner samples), "
              "partner offset %ld frames, total %.1f s\n",
              ack_s, still_s, modes_s, in_agent.size(), in_partner.size(), agent.offset_frames(), total_s);
  EXPECT_LT(total_s, 90.0);
}
