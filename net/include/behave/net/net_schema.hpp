// The network outputs' option tables (core/schema.hpp), one per module, with paths from the
// configuration's root: the HTTP/WebSocket server (http.*, ws.*), UDP frames (udp_out.*), UDP
// audio ingest (udp_in.*), Greta's ZeroMQ stream and ASAP lines (greta.zmq.*, greta.asap.*) and
// VMC (vmc.*). Each module's validate() checks its struct against its table; the daemon's
// configuration mounts the same tables (docs/configuration.md is generated from them).
// Thread safety: the tables are built once and immutable.
#pragma once

#include "behave/core/schema.hpp"
#include "behave/net/greta_asap.hpp"
#include "behave/net/greta_zmq.hpp"
#include "behave/net/http_server.hpp"
#include "behave/net/udp_frames.hpp"
#include "behave/net/udp_ingest.hpp"
#include "behave/net/vmc.hpp"

namespace behave::net {

const core::schema::Schema<HttpServerOptions>& http_server_schema();
const core::schema::Schema<UdpFrameSinkConfig>& udp_out_schema();
const core::schema::Schema<UdpIngestConfig>& udp_in_schema();
const core::schema::Schema<GretaZmqConfig>& greta_zmq_schema();
const core::schema::Schema<GretaAsapConfig>& greta_asap_schema();
const core::schema::Schema<VmcConfig>& vmc_schema();

// A stream id as the protocols define it: [A-Za-z0-9_.-]{1,32}.
bool valid_stream_id(const std::string& s);

// Runs `table`'s checks on `value`: "" when valid, else the message.
template <class S>
std::string schema_error(const core::schema::Schema<S>& table, const S& value) {
  try {
    table.validate(value);
  } catch (const core::JsonError& e) {
    return e.what();
  }
  return {};
}

}  // namespace behave::net
