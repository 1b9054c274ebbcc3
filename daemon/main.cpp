// behaved: the real-time daemon. Loads the configuration and the model, starts the pipeline
// workers, the HTTP/WebSocket server and the push outputs, opens the audio source (the
// microphone if there is one, else the bundled sample speech looped), tells systemd it is ready,
// and runs until SIGINT/SIGTERM (drain, exit 0); SIGHUP re-reads the configuration.
#include <fcntl.h>
#include <malloc.h>
#include <poll.h>
#include <signal.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <spdlog/spdlog.h>

#include "behave/config/daemon_config.hpp"
#include "behave/core/model.hpp"
#include "behave/core/rules.hpp"
#include "behave/features/audio.hpp"
#include "behave/net/greta_zmq.hpp"
#include "behave/net/http_server.hpp"
#include "behave/net/udp_frames.hpp"
#include "behave/net/udp_ingest.hpp"
#include "behave/net/vmc.hpp"
#include "behave/net/bind_error.hpp"
#include "behave/version.hpp"
#include "data_paths.hpp"
#include "exit_codes.hpp"
#include "outputs.hpp"
#include "pipeline.hpp"
#include "sources.hpp"
#include "stderr_capture.hpp"

namespace fs = std::filesystem;
using namespace behave;

namespace {

using Clock = std::chrono::steady_clock;

spdlog::level::level_enum level_of(config::LogLevel l) {
  switch (l) {
    case config::LogLevel::trace: return spdlog::level::trace;
    case config::LogLevel::debug: return spdlog::level::debug;
    case config::LogLevel::info: return spdlog::level::info;
    case config::LogLevel::warn: return spdlog::level::warn;
    case config::LogLevel::error: return spdlog::level::err;
  }
  return spdlog::level::info;
}

// `console`: where standard error went before the libraries' lines were captured (stderr_capture.hpp).
void setup_logging(const config::LogConfig& c, FILE* console) {
  std::shared_ptr<spdlog::logger> log;
  if (c.target == config::LogTarget::journal) log = std::make_shared<spdlog::logger>("behaved", std::make_shared<spdlog::sinks::systemd_sink_mt>());
  else log = std::make_shared<spdlog::logger>("behaved", std::make_shared<spdlog::sinks::stdout_sink_base<spdlog::details::console_mutex>>(console));
  log->set_level(level_of(c.level));
  log->flush_on(spdlog::level::info);
  spdlog::set_default_logger(log);
}

int machine_cores() { return static_cast<int>(std::max(1u, std::thread::hardware_concurrency())); }

// inference.workers, 0 resolved: the cores that LibTorch's threads leave, at least one.
int effective_workers(const config::SchedulingConfig& s) {
  return s.workers > 0 ? s.workers : std::max(1, machine_cores() / std::max(1, s.torch_threads));
}

daemon::PipelineOptions pipeline_options(const config::DaemonConfig& c) {
  daemon::PipelineOptions o;
  o.stream.smoothing = c.smoothing;
  o.workers = effective_workers(c.scheduling);
  o.batch_max = c.scheduling.batch_max;
  o.daemon = std::string("behaved/") + kVersion;
  o.conversation = c.conversation;
  // The listener's and the style's draws: inference.seed, 1 when it is 0 (behave generate/rules
  // --partner use the same rule, so a dialogue gives the same frames offline).
  o.conversation_seed = c.inference.seed ? c.inference.seed : 1;
  return o;
}

// Signals: whichever thread the kernel delivers them to (libraries such as OpenBLAS start
// threads before main()), the handler only writes the signal number to a pipe that the main
// loop reads: async-signal-safe, and nothing is lost or run on a foreign thread.
int g_signal_pipe[2] = {-1, -1};

extern "C" void on_signal(int sig) {
  const unsigned char b = static_cast<unsigned char>(sig);
  const int saved = errno;
  (void)!::write(g_signal_pipe[1], &b, 1);
  errno = saved;
}

void install_signal_handlers() {
  if (::pipe2(g_signal_pipe, O_CLOEXEC | O_NONBLOCK) != 0) throw std::runtime_error("pipe2 failed");
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  for (const int s : {SIGINT, SIGTERM, SIGHUP}) ::sigaction(s, &sa, nullptr);
  ::signal(SIGPIPE, SIG_IGN);
  // A file over RLIMIT_FSIZE (or a full disk) is a write error for the CSV recorder to report,
  // not a signal that kills the daemon.
  ::signal(SIGXFSZ, SIG_IGN);
}

// The next signal within timeout_ms, or 0.
int next_signal(int timeout_ms) {
  pollfd p{g_signal_pipe[0], POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) <= 0) return 0;
  unsigned char b = 0;
  return ::read(g_signal_pipe[0], &b, 1) == 1 ? b : 0;
}

}  // namespace

int main(int argc, char** argv) {
  // glibc gives each thread that allocates its own heap arena (up to 8 per core), and every arena
  // keeps its own high-water mark: with the workers', LibTorch's and the network's threads that
  // is 40 MB more peak RSS for the same work. Two arenas measure the same latency and CPU up to
  // 150 streams (README, "Memory"). MALLOC_ARENA_MAX in the environment still decides.
  const char* arenas_env = std::getenv("MALLOC_ARENA_MAX");
  if (!arenas_env) mallopt(M_ARENA_MAX, 2);
  CLI::App app{"behaved: the behave daemon. Speech audio in (microphone, WebSocket, UDP or a file), facial action units, head "
               "rotation and gaze out at 30 fps (WebSocket, UDP, Greta over ZeroMQ, VMC)."};
  std::string config_path, check_path;
  bool print_default = false, list_devices = false;
  app.add_option("-c,--config", config_path, "Configuration file (JSON); without it every key has its default");
  app.add_flag("--print-default-config", print_default, "Print the configuration with every key at its default, and exit");
  bool print_reference = false;
  app.add_flag("--print-config-reference", print_reference,
               "Print the reference of every configuration key (Markdown: docs/configuration.md), and exit");
  app.add_option("--check-config", check_path, "Validate a configuration file, print what would listen where, and exit");
  app.add_flag("--list-devices", list_devices, "List the audio input devices, and exit");
  app.set_version_flag("-V,--version", std::string("behaved ") + kVersion + " (git " + kGitRevision + ")");
  app.footer(
      "Watch the frames: open http://127.0.0.1:8765/ (the live viewer) or connect a WebSocket client to "
      "ws://127.0.0.1:8765/v1/frames.\n" + std::string(daemon::kExitCodesHelp));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return daemon::kExitUsage;
  }

  if (print_default) {
    std::fputs(config::default_config_text().c_str(), stdout);
    return 0;
  }
  if (print_reference) {
    std::fputs(config::configuration_reference().c_str(), stdout);
    return 0;
  }
  if (list_devices) {
    const auto d = daemon::list_input_devices();
    if (d.empty()) std::puts("no audio input device");
    for (const auto& l : d) std::puts(l.c_str());
    return 0;
  }
  if (!check_path.empty()) {
    try {
      const auto c = config::load_config(check_path);
      std::printf("%s: valid\n%s", check_path.c_str(), config::describe_binds(c).c_str());
      return daemon::kExitOk;
    } catch (const config::ConfigError& e) {
      std::fprintf(stderr, "behaved: %s\n", e.what());
      return daemon::kExitConfig;
    }
  }

  config::DaemonConfig cfg;
  try {
    if (!config_path.empty()) cfg = config::load_config(config_path);
  } catch (const config::ConfigError& e) {
    std::fprintf(stderr, "behaved: %s\n", e.what());
    return daemon::kExitConfig;
  }
  // From here the libraries' own lines on standard error (ALSA, PortAudio, libmpg123) go through the
  // log, rate-limited; the log and the daemon's own console lines go to the original stderr.
  std::string capture_error;
  auto capture = daemon::StderrCapture::open({}, capture_error);
  FILE* console = capture ? capture->original() : stderr;
  setup_logging(cfg.log, console);
  if (capture) capture->forward(spdlog::default_logger());
  else spdlog::warn("{}; the libraries' lines go to stderr as they are", capture_error);
  // Relative data paths: the working directory, else the installed data directory (logged).
  for (auto [key, path] : {std::pair<const char*, std::string*>{"model", &cfg.model},
                           {"http.web_root", &cfg.http.web_root},
                           {"source.fallback_file", &cfg.source.fallback_file}}) {
    if (std::string(key) == "model" && cfg.uses_rules()) continue;
    std::string note;
    *path = daemon::find_data_path(*path, note);
    if (!note.empty()) spdlog::info("{}: {}", key, note);
  }
  install_signal_handlers();
  const auto started = Clock::now();

  // inference.torch_threads: LibTorch's (and OpenBLAS's) threads, before any network runs; and
  // oneDNN's primitive cache sized for every batch size the workers may run.
  core::set_inference_threads(cfg.scheduling.torch_threads);
  const int primitive_cache = core::reserve_inference_batches(cfg.scheduling.batch_max);
  // The behaviour source: the bundle loaded, validated and warmed up before anything listens, or
  // the rules teacher.
  std::unique_ptr<core::Model> model;
  std::unique_ptr<core::BehaviourSource> source;
  try {
    if (cfg.uses_rules()) {
      core::RulesOptions r;
      r.seed = cfg.inference.seed ? cfg.inference.seed : 1;  // inference.seed: 0 means the teacher's default
      source = std::make_unique<core::RulesSource>(r);
      spdlog::info("model: the rule-based visual-prosody teacher");
    } else {
      std::vector<std::string> warnings;
      model = std::make_unique<core::Model>(core::Model::load(cfg.model, &warnings));
      for (const auto& w : warnings) spdlog::warn("model: {}", w);
      source = std::make_unique<core::ModelSource>(*model, cfg.windows, cfg.inference);
      // Warm-up: one window through the network (first calls allocate and pack weights); the
      // pipeline's workers then run every batch size once (Pipeline::start).
      const int T = model->window_frames();
      std::vector<float> x(static_cast<std::size_t>(T) * core::kNumInputs, 0.5f), y(static_cast<std::size_t>(T) * core::kNumOutputs);
      const auto t0 = Clock::now();
      for (int i = 0; i < 3; ++i) model->run_normalised(x.data(), 1, T, y.data());
      spdlog::info("model {} ({}) loaded and warmed up: {:.1f} ms per window", cfg.model, source->name(),
                   std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / 3);
    }
  } catch (const std::exception& e) {
    spdlog::error("model {}: {}", cfg.model, e.what());
    return daemon::kExitModel;
  }
  daemon::Metrics metrics;
  std::unique_ptr<daemon::Pipeline> pipeline;
  try {
    pipeline = std::make_unique<daemon::Pipeline>(*source, pipeline_options(cfg), metrics);
  } catch (const std::exception& e) {
    spdlog::error("pipeline: {}", e.what());
    return daemon::kExitFailure;
  }
  spdlog::debug("memory: {} malloc arena(s){}", arenas_env ? arenas_env : "2", arenas_env ? " (MALLOC_ARENA_MAX)" : "");
  spdlog::info("latency: announced {:.3f} s = {}", pipeline->latency_s(), pipeline->latency_breakdown());
  const int workers = effective_workers(cfg.scheduling);
  const int cores = machine_cores();
  spdlog::info("inference: {} worker(s){}, LibTorch {} thread(s), batches of up to {} windows, {} core(s)", workers,
               cfg.scheduling.workers == 0 ? " (inference.workers 0: the cores / torch_threads)" : "", core::inference_threads(),
               cfg.scheduling.batch_max, cores);
  if (primitive_cache >= 0) spdlog::debug("inference: oneDNN primitive cache {} entries", primitive_cache);
  if (workers * core::inference_threads() > cores)
    spdlog::warn("inference: {} workers x {} LibTorch threads = {} threads for {} core(s): they compete for the cores (set "
                 "inference.workers to 0, or lower torch_threads)",
                 workers, core::inference_threads(), workers * core::inference_threads(), cores);

  // Outputs.
  boost::asio::io_context io;
  auto work = boost::asio::make_work_guard(io);
  std::thread io_thread([&] { io.run(); });
  daemon::Outputs outputs(cfg, *pipeline, metrics, io);
  outputs.set_health_details({{"workers", workers}, {"torch_threads", core::inference_threads()}});
  std::unique_ptr<net::HttpServer> server;
  try {
    outputs.start();
    // The audio the file source will play (for the viewer's /v1/audio), decided as below.
    std::string audio;
    if (cfg.source.mode == config::SourceMode::file) audio = cfg.source.file.path;
    else if (cfg.source.mode == config::SourceMode::automatic)
      audio = !cfg.source.file.path.empty() ? cfg.source.file.path
              : (cfg.source.mic.enabled && daemon::microphone_available()) ? std::string()
                                                                           : cfg.source.fallback_file;
    server = outputs.make_server(started, audio);
    server->start();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    outputs.stop();
    work.reset();
    io.stop();
    io_thread.join();
    return dynamic_cast<const net::BindError*>(&e) ? daemon::kExitBind : daemon::kExitFailure;
  }
  pipeline->start();
  spdlog::info("listening: http://{}:{}/ (viewer), ws://{}:{}/v1/frames, /v1/ingest, /healthz, /metrics", cfg.http.bind,
               server->port(), cfg.http.bind, server->port());

  // The audio source.
  std::unique_ptr<daemon::MicSource> mic;
  std::unique_ptr<daemon::FileSource> file;
  try {
    const auto use_file = [&](const std::string& path, bool loop, bool paced) {
      // The local voice is stream "mic" whatever plays it, so `auto` subscribers find it.
      file = std::make_unique<daemon::FileSource>(*pipeline, path, paced, loop, "mic");
      file->start();
      spdlog::info("source: file {} ({}, {})", path, paced ? "paced in real time" : "unpaced", loop ? "looped" : "once");
    };
    switch (cfg.source.mode) {
      case config::SourceMode::mic:
        mic = std::make_unique<daemon::MicSource>(*pipeline, cfg.source.mic, metrics);
        mic->start();
        break;
      case config::SourceMode::file: use_file(cfg.source.file.path, cfg.source.file.loop, cfg.source.file.paced); break;
      case config::SourceMode::automatic:
        if (!cfg.source.file.path.empty()) {
          use_file(cfg.source.file.path, cfg.source.file.loop, cfg.source.file.paced);
        } else if (cfg.source.mic.enabled && daemon::microphone_available()) {
          mic = std::make_unique<daemon::MicSource>(*pipeline, cfg.source.mic, metrics);
          mic->start();
        } else if (!cfg.source.fallback_file.empty()) {
          spdlog::info("no microphone: playing the sample speech instead");
          use_file(cfg.source.fallback_file, true, true);
        }
        break;
      case config::SourceMode::none: spdlog::info("source: none (network ingest only)"); break;
    }
  } catch (const std::exception& e) {
    spdlog::error("source: {}", e.what());
    server->stop();
    pipeline->stop();
    outputs.stop();
    work.reset();
    io.stop();
    io_thread.join();
    return daemon::kExitAudio;
  }

  if (mic) outputs.set_source_problem([m = mic.get()] { return m->problem(); });
  outputs.set_ready();
  sd_notify(0, "READY=1");
  spdlog::info("ready ({:.2f} s after start)", std::chrono::duration<double>(Clock::now() - started).count());
  std::fprintf(console, "behaved: watch the frames at http://%s:%u/ or ws://%s:%u/v1/frames\n", cfg.http.bind.c_str(),
               server->port(), cfg.http.bind.c_str(), server->port());

  // Main loop: signals, the watchdog, the end of an unlooped file.
  std::uint64_t watchdog_us = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_us) > 0;
  for (;;) {
    const int sig = next_signal(200);
    if (watchdog) sd_notify(0, "WATCHDOG=1");
    metrics.set("behave_streams", "", static_cast<double>(pipeline->active_streams()), "Open streams");
    if (sig == SIGINT || sig == SIGTERM) {
      spdlog::info("{}: stopping", sig == SIGINT ? "SIGINT" : "SIGTERM");
      break;
    }
    if (sig == SIGHUP) {
      if (config_path.empty()) {
        spdlog::info("SIGHUP: no configuration file to reload");
        continue;
      }
      try {
        // Only a regular file: opening a FIFO without a writer (or a device) would block this
        // loop, and with it SIGTERM.
        std::error_code fec;
        if (!std::filesystem::is_regular_file(config_path, fec))
          throw config::ConfigError(config_path + ": not a regular file (a reload reads only regular files)");
        const auto next = config::load_config(config_path);
        // Applied live: the log level. The rest needs a restart (logged, never half-applied).
        spdlog::default_logger()->set_level(level_of(next.log.level));
        if (!(config::to_json(next) == config::to_json(cfg)))
          spdlog::warn("SIGHUP: {} is valid; log.level applied, other changes take effect at the next start", config_path);
        else
          spdlog::info("SIGHUP: {} reloaded, unchanged", config_path);
        cfg.log = next.log;
      } catch (const config::ConfigError& e) {
        spdlog::error("SIGHUP: {} rejected, the running configuration stays: {}", config_path, e.what());
        metrics.add("behave_config_reload_errors_total", "", 1, "Rejected configuration reloads");
      }
    }
  }
  sd_notify(0, "STOPPING=1");
  // The drain (shutdown.drain_s): /healthz 503 "draining", no new stream; the open network ingest
  // streams get drain_s to finish (their `end` published), then the rest end with "shutdown".
  outputs.begin_drain();
  if (const std::size_t open = pipeline->active_ingest_streams(); open > 0 && cfg.shutdown.drain_s > 0) {
    spdlog::info("draining: {} ingest stream(s) open; they get up to {} s (shutdown.drain_s); a second signal ends them now",
                 open, cfg.shutdown.drain_s);
    const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(cfg.shutdown.drain_s));
    for (;;) {
      const int again = next_signal(100);
      if (watchdog) sd_notify(0, "WATCHDOG=1");
      if (again == SIGINT || again == SIGTERM) {
        spdlog::info("{} again: ending {} stream(s) now", again == SIGINT ? "SIGINT" : "SIGTERM", outputs.open_ingest_streams());
        break;
      }
      const std::size_t left = pipeline->active_ingest_streams();
      if (left == 0) {
        spdlog::info("drained: every ingest stream ended by itself");
        break;
      }
      if (Clock::now() >= until) {
        const std::size_t open_now = outputs.open_ingest_streams();
        spdlog::info("shutdown.drain_s ({} s) elapsed: ending {} ingest stream(s) (reason shutdown){}", cfg.shutdown.drain_s, open_now,
                     left > open_now ? fmt::format("; {} ended stream(s) send their last frames at once", left - open_now) : "");
        break;
      }
    }
  }
  if (mic) mic->stop();
  if (file) file->stop();
  outputs.stop_ingest();
  pipeline->stop();  // every stream ends with its frames and `end`
  server->stop();
  outputs.stop();
  work.reset();
  io.stop();
  io_thread.join();
  spdlog::info("stopped");
  if (mic && mic->abandoned()) {
    // Its thread is still inside the audio library (a hung sound server): the library's exit
    // handlers would wait for it. Everything of ours is done and flushed.
    capture.reset();
    spdlog::shutdown();
    std::fflush(nullptr);
    std::_Exit(0);
  }
  return 0;
}
