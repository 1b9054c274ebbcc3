// End-to-end test of the live viewer (web/, served at GET / by behaved): the real daemon with the
// file source looped, and headless Chromium driven over the Chrome DevTools Protocol with the
// project's WebSocket client. The page must show frames moving the face without any console
// message, survive a daemon restart (reconnect with backoff), and leave a screenshot in the build
// directory. Every wait has a deadline; Chromium and the daemons are killed on every path (RAII).
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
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

}  // namespace

TEST(ViewerE2E, ThePageShowsTheStreamMovesTheFaceAndReconnectsAfterARestart) {
  ASSERT_TRUE(fs::exists(kChromium)) << kChromium << " is not installed (scripts/setup.sh installs it)";
  const auto t_start = Clock::now();
  const Ports ports;
  std::optional<Daemon> daemon;
  daemon.emplace(config(ports));
  Chromium chromium;
  Cdp page(chromium.port());
  page.call("Runtime.enable");
  page.call("Log.enable");
  page.call("Page.enable");
  page.call("Emulation.setDeviceMetricsOverride",
            {{"width", 1280}, {"height", 800}, {"deviceScaleFactor", 1}, {"mobile", false}});
  page.call("Emulation.setEmulatedMedia", {{"features", json::array({{{"name", "prefers-color-scheme"}, {"value", "light"}}})}});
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
