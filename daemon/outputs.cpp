#include "outputs.hpp"

#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "behave/core/formats.hpp"

namespace behave::daemon {

namespace fs = std::filesystem;

Outputs::Outputs(const config::DaemonConfig& cfg, Pipeline& pipeline, Metrics& metrics, boost::asio::io_context& io)
    : cfg_(cfg), pipeline_(pipeline), metrics_(metrics), io_(io) {}

Outputs::~Outputs() { stop(); }

void Outputs::start() {
  auto log = spdlog::default_logger();
  if (cfg_.udp_out.enabled) {
    udp_out_ = std::make_unique<net::UdpFrameSink>(io_, cfg_.udp_out, log);
    spdlog::info("udp_out: frames to {} target(s)", cfg_.udp_out.targets.size());
  }
  if (cfg_.greta_zmq.enabled) {
    zmq_ = std::make_unique<net::GretaZmqPublisher>(cfg_.greta_zmq, log);  // throws net::BindError naming the endpoint
    spdlog::info("greta.zmq: PUB on {} (XPUB: the HEADER first to every subscriber)", zmq_->endpoint());
  }
  if (cfg_.greta_asap.enabled) {
    asap_ = std::make_unique<net::GretaAsapClient>(cfg_.greta_asap, log);
    spdlog::info("greta.asap: lines to {}", cfg_.greta_asap.connect);
  }
  if (cfg_.vmc.enabled) {
    vmc_ = std::make_unique<net::VmcSink>(cfg_.vmc, log);
    spdlog::info("vmc: OSC to {}", cfg_.vmc.target);
  }
  if (cfg_.udp_in.enabled) {
    net::UdpIngestCallbacks cb;
    cb.on_start = [this](const std::string& name, std::uint64_t, std::uint32_t rate) {
      if (draining_) {  // its audio finds no stream and is dropped
        spdlog::info("udp_in: stream {} refused: draining", name);
        metrics_.add("behave_udp_streams_refused_total", "reason=\"draining\"", 1, "UDP ingest streams not opened");
        return;
      }
      std::string err;
      auto s = pipeline_.open(name, "udp", rate, true, err);
      std::lock_guard<std::mutex> l(mu_);
      if (s) udp_streams_[name] = s;
      else spdlog::warn("udp_in: stream {}: {}", name, err);
    };
    cb.on_audio = [this](const std::string& name, const float* x, std::size_t n) {
      Pipeline::StreamPtr s;
      {
        std::lock_guard<std::mutex> l(mu_);
        const auto it = udp_streams_.find(name);
        if (it != udp_streams_.end()) s = it->second;
      }
      if (s) pipeline_.push(*s, x, n);
    };
    cb.on_end = [this](const std::string& name, const std::string& reason) {
      Pipeline::StreamPtr s;
      {
        std::lock_guard<std::mutex> l(mu_);
        const auto it = udp_streams_.find(name);
        if (it == udp_streams_.end()) return;
        s = it->second;
        udp_streams_.erase(it);
      }
      pipeline_.close(*s, reason);
    };
    udp_in_ = std::make_unique<net::UdpIngest>(io_, cfg_.udp_in, cb, log);
    spdlog::info("udp_in: audio on {} (port {})", cfg_.udp_in.bind, udp_in_->port());
  }
  if (!cfg_.csv_out.dir.empty() && (cfg_.csv_out.openface || cfg_.csv_out.greta25))
    csv_ = std::make_unique<CsvRecorder>(cfg_.csv_out, metrics_);
  pipeline_.add_sink(this);
}

std::unique_ptr<net::HttpServer> Outputs::make_server(std::chrono::steady_clock::time_point started,
                                                      const std::string& audio_file) {
  started_ = started;
  net::HttpServerOptions o = cfg_.http;  // with the token in effect (parse_config resolved http.token_file)
  o.audio_file = audio_file;
  if (!o.web_root.empty() && !fs::is_directory(o.web_root)) {
    spdlog::warn("http.web_root {}: not a directory; the viewer is off", o.web_root);
    o.web_root.clear();
  }
  auto s = std::make_unique<net::HttpServer>(o, *this, spdlog::default_logger());
  server_ = s.get();
  return s;
}

void Outputs::begin_drain() {
  draining_ = true;
  if (server_) server_->set_draining();
}

std::size_t Outputs::open_ingest_streams() {
  std::lock_guard<std::mutex> l(mu_);
  return sessions_.size() + udp_streams_.size();
}

void Outputs::stop_ingest() {
  if (udp_in_) udp_in_->stop();
}

void Outputs::stop() {
  if (udp_in_) udp_in_->stop();
  if (udp_out_) udp_out_->stop();
  if (zmq_) zmq_->stop();
  if (asap_) asap_->stop();
  if (vmc_) vmc_->stop();
  if (csv_) csv_->stop();
}

// ---- ServerHandler ---------------------------------------------------------------------------

std::string Outputs::healthz(int& status) {
  status = 200;
  const double up = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  nlohmann::json j{{"status", "ok"},
                   {"uptime_s", std::round(up * 10) / 10},
                   {"model", cfg_.uses_rules() ? "rules" : cfg_.model},
                   {"streams", pipeline_.active_streams()}};
  j.update(health_details_);
  // 503 for whatever a load balancer should not send a new stream to.
  if (draining_ || !ready_) {
    status = 503;
    j["status"] = draining_ ? "draining" : "starting";
    return j.dump();
  }
  if (server_ && server_->ingest_full()) {
    status = 503;
    j["status"] = "full";
    j["reason"] = "ws.max_ingest (" + std::to_string(cfg_.http.max_ingest) + ") ingest or ws.max_clients (" +
                  std::to_string(cfg_.http.max_clients) + ") connections are open";
    return j.dump();
  }
  std::function<std::string()> problem;
  {
    std::lock_guard<std::mutex> l(mu_);
    problem = source_problem_;
  }
  if (problem)
    if (const std::string p = problem(); !p.empty()) {
      j["status"] = "degraded";
      j["reason"] = p;
    }
  return j.dump();
}

std::string Outputs::metrics_text() {
  if (zmq_) {
    const auto c = zmq_->counters();
    metrics_.set("behave_greta_zmq_messages", "kind=\"data\"", static_cast<double>(c.data), "Greta ZeroMQ messages sent");
    metrics_.set("behave_greta_zmq_messages", "kind=\"neutral\"", static_cast<double>(c.neutral));
    metrics_.set("behave_frames_dropped_total_greta", "", static_cast<double>(c.queue_dropped), "Frames the Greta queue dropped");
  }
  if (udp_in_) {
    const auto st = udp_in_->stats();
    for (std::size_t r = 0; r < st.packets.size(); ++r)
      metrics_.set("behave_udp_ingest_packets_total", "result=\"" + std::string(net::result_name(static_cast<net::UdpIngestResult>(r))) + "\"",
                   static_cast<double>(st.packets[r]), "UDP audio datagrams by result");
    metrics_.set("behave_udp_kernel_drops_total", "", static_cast<double>(udp_in_->kernel_drops()),
                 "UDP audio datagrams the kernel dropped (receive buffer full)");
    metrics_.set("behave_udp_receive_buffer_bytes", "", static_cast<double>(udp_in_->receive_buffer_bytes()),
                 "The UDP audio socket's receive buffer");
  }
  return metrics_.text();
}

std::string Outputs::inactive_hello(const std::string& id) {
  StreamInfo s;
  s.id = id;
  s.source = id == "mic" ? "mic" : "ws";
  return pipeline_.hello_json(s, false);
}

std::string Outputs::ingest_start(std::uint64_t session, const net::IngestStart& st, std::string& message) {
  std::string err;
  StreamRequest req;
  req.role = st.role;
  req.partner = st.partner;
  req.publish = st.publish;
  req.continuous = st.continuous;
  if (!st.style_json.empty()) {
    try {
      req.style = core::style_from_json(nlohmann::json::parse(st.style_json), cfg_.conversation.style, "style");
    } catch (const std::exception& e) {  // the server checked it is a JSON object
      message = e.what();
      return "bad_start";
    }
  }
  if (!cfg_.conversation.enabled && (!st.role.empty() || !st.partner.empty() || !st.style_json.empty())) {
    message = "role, partner and style need the conversation layer (conversation.enabled is false)";
    return "bad_start";
  }
  auto s = pipeline_.open(st.stream_id, "ws", st.sample_rate, true, err, req);
  if (!s) {
    message = "stream " + st.stream_id + " is already open";
    return err;
  }
  std::lock_guard<std::mutex> l(mu_);
  sessions_[session] = s;
  return "";
}

std::string Outputs::set_style(std::uint64_t session, const std::string& stream, const std::string& json, std::string& reply) {
  std::string id = stream;
  if (id.empty()) {
    std::lock_guard<std::mutex> l(mu_);
    const auto it = sessions_.find(session);
    if (it == sessions_.end()) {
      reply = "no open stream on this connection: send start first, or name the stream";
      return "not_started";
    }
    id = pipeline_.info(*it->second).id;
  }
  nlohmann::json fields;
  try {
    fields = nlohmann::json::parse(json);
  } catch (const std::exception&) {
    reply = "not JSON";
    return "bad_json";
  }
  return pipeline_.set_style(id, fields, reply);
}

double Outputs::ingest_audio(std::uint64_t session, const float* mono, std::size_t n) {
  Pipeline::StreamPtr s;
  {
    std::lock_guard<std::mutex> l(mu_);
    const auto it = sessions_.find(session);
    if (it == sessions_.end()) return 0;
    s = it->second;
  }
  pipeline_.push(*s, mono, n);
  return pipeline_.buffered_seconds(*s);
}

double Outputs::buffered_seconds(std::uint64_t session) {
  std::lock_guard<std::mutex> l(mu_);
  const auto it = sessions_.find(session);
  return it == sessions_.end() ? 0.0 : pipeline_.buffered_seconds(*it->second);
}

void Outputs::ingest_stop(std::uint64_t session, const std::string& reason) {
  Pipeline::StreamPtr s;
  {
    std::lock_guard<std::mutex> l(mu_);
    const auto it = sessions_.find(session);
    if (it == sessions_.end()) return;
    s = it->second;
    sessions_.erase(it);
  }
  pipeline_.close(*s, reason);
}

// ---- Sink --------------------------------------------------------------------------------------

bool Outputs::is_push_target(const std::string& id) {
  std::lock_guard<std::mutex> l(mu_);
  if (cfg_.outputs.source != "auto") return id == cfg_.outputs.source;
  for (auto it = active_.rbegin(); it != active_.rend(); ++it)
    if (it->second) return it->first == id;
  return id == "mic";
}

void Outputs::hello(const StreamInfo& s, const std::string& json) {
  // A partner without a face of its own: its subscribers (and ingest client) learn of it, the
  // recordings and the push outputs do not.
  if (s.publish) {
    std::lock_guard<std::mutex> l(mu_);
    active_.emplace_back(s.id, s.is_ingest);
  }
  if (csv_ && s.publish) csv_->hello(s.id, s.epoch, s.role == "agent");
  // "auto" subscribers follow the newest ingest stream with a face: not a partner's.
  if (server_) server_->stream_hello(s.id, json, s.is_ingest && s.publish);
  if (udp_out_ && s.publish) udp_out_->hello(s.id, s.epoch, json);
}

void Outputs::frame(const StreamInfo& s, const OutFrame& out) {
  const core::BehaviourFrame& f = out.frame;
  if (server_) server_->stream_frame(s.id, out.json);
  if (csv_) csv_->frame(s.id, s.epoch, f, out.mode);
  if ((udp_out_ || zmq_ || asap_ || vmc_) && is_push_target(s.id)) {
    if (udp_out_) udp_out_->frame(s.id, s.epoch, f, out.json.get());
    if (zmq_) zmq_->push(f);
    if (asap_) asap_->push(f);
    if (vmc_) vmc_->push(f);
  }
}

void Outputs::end(const StreamInfo& s, const std::string& json) {
  if (server_) server_->stream_end(s.id, json);
  if (!s.publish) return;
  if (asap_ && is_push_target(s.id)) asap_->end_of_stream();
  if (udp_out_) udp_out_->end(s.id, s.epoch, json);
  if (csv_) csv_->end(s.id, s.epoch);
  std::lock_guard<std::mutex> l(mu_);
  std::erase_if(active_, [&](const auto& a) { return a.first == s.id; });
}

void Outputs::computed(const StreamInfo& s, const OutFrame& f) {
  if (server_) server_->ingest_frame(s.id, f.json);
}

void Outputs::computed_end(const StreamInfo& s, const std::string& json) {
  if (server_) server_->ingest_end(s.id, json);
}

}  // namespace behave::daemon
