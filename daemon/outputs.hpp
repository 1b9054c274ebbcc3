// Wiring between the pipeline and the network: the HTTP/WebSocket server's handler (health,
// metrics, WebSocket ingest → pipeline streams), the UDP audio ingest, and the pipeline's sink
// that fans frames out to WebSocket subscribers, UDP targets, Greta (ZeroMQ), VMC and the CSV
// recorder. Push outputs (UDP, ZeroMQ, VMC) follow outputs.source: a stream id, or `auto` = the
// most recently started active ingest stream, else `mic` (protocols.md §1.3).
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <nlohmann/json.hpp>

#include "behave/config/daemon_config.hpp"
#include "behave/net/greta_asap.hpp"
#include "behave/net/greta_zmq.hpp"
#include "behave/net/http_server.hpp"
#include "behave/net/udp_frames.hpp"
#include "behave/net/udp_ingest.hpp"
#include "behave/net/vmc.hpp"
#include "csv_recorder.hpp"
#include "metrics.hpp"
#include "pipeline.hpp"

namespace behave::daemon {

class Outputs : public net::ServerHandler, public Sink {
 public:
  Outputs(const config::DaemonConfig& cfg, Pipeline& pipeline, Metrics& metrics, boost::asio::io_context& io);
  ~Outputs() override;

  // Binds the push outputs and the UDP ingest that are enabled (throws std::runtime_error naming
  // the interface when an enabled one cannot bind) and registers with the pipeline.
  void start();
  // audio_file: the file source's audio, served at /v1/audio for the viewer ("" = none).
  std::unique_ptr<net::HttpServer> make_server(std::chrono::steady_clock::time_point started, const std::string& audio_file);
  void stop_ingest();  // UDP ingest: ends its streams
  // Added to every /healthz answer (e.g. the threads in use); before make_server().
  void set_health_details(nlohmann::json details) { health_details_ = std::move(details); }
  // What is wrong with the configured audio source ("" = nothing): /healthz then says
  // "degraded" with this as its reason (HTTP 200: the daemon still serves ingest and subscribers).
  void set_source_problem(std::function<std::string()> f) {
    std::lock_guard<std::mutex> l(mu_);
    source_problem_ = std::move(f);
  }
  // /healthz answers 503 {"status":"starting"} until this is called (the model loaded, the
  // workers warmed up, the source open), so a load balancer or a probe waits for a daemon that
  // can serve.
  void set_ready() { ready_ = true; }
  // SIGTERM: /healthz answers 503 "draining" from now on, the HTTP server takes no new ingest
  // connection or stream, UDP ingest opens no new stream (its datagrams are dropped and counted);
  // open streams go on.
  void begin_drain();
  // Ingest streams still open by their clients (WebSocket sessions with a stream, UDP streams).
  std::size_t open_ingest_streams();
  void stop();         // push outputs; writes the Greta 25 fps CSVs

  // ServerHandler
  std::string healthz(int& http_status) override;
  std::string metrics_text() override;
  std::string inactive_hello(const std::string& stream_id) override;
  std::string ingest_start(std::uint64_t session, const net::IngestStart& s, std::string& message) override;
  double ingest_audio(std::uint64_t session, const float* mono, std::size_t n) override;
  double buffered_seconds(std::uint64_t session) override;
  void ingest_stop(std::uint64_t session, const std::string& reason) override;
  std::string set_style(std::uint64_t session, const std::string& stream, const std::string& json, std::string& reply) override;

  // Sink
  void hello(const StreamInfo& s, const std::string& json) override;
  void frame(const StreamInfo& s, const OutFrame& f) override;
  void end(const StreamInfo& s, const std::string& json) override;
  void computed(const StreamInfo& s, const OutFrame& f) override;
  void computed_end(const StreamInfo& s, const std::string& json) override;

 private:
  bool is_push_target(const std::string& id);

  config::DaemonConfig cfg_;
  Pipeline& pipeline_;
  Metrics& metrics_;
  boost::asio::io_context& io_;
  net::HttpServer* server_ = nullptr;
  std::chrono::steady_clock::time_point started_;
  std::unique_ptr<net::UdpFrameSink> udp_out_;
  std::unique_ptr<net::GretaZmqPublisher> zmq_;
  std::unique_ptr<net::GretaAsapClient> asap_;
  std::unique_ptr<net::VmcSink> vmc_;
  std::unique_ptr<net::UdpIngest> udp_in_;

  std::mutex mu_;
  std::map<std::uint64_t, Pipeline::StreamPtr> sessions_;      // WebSocket ingest
  std::map<std::string, Pipeline::StreamPtr> udp_streams_;     // UDP ingest by name
  std::vector<std::pair<std::string, bool>> active_;           // open streams in start order (id, is_ingest)
  std::unique_ptr<CsvRecorder> csv_;
  nlohmann::json health_details_ = nlohmann::json::object();
  std::atomic<bool> ready_{false};
  std::atomic<bool> draining_{false};
  std::function<std::string()> source_problem_;
};

}  // namespace behave::daemon
