# behave_net: the wire protocols (protocols.md): the Beast HTTP/WebSocket server, UDP frames
# and audio ingest, Greta's ZeroMQ stream and ASAP lines, VMC over OSC, and their option tables.
# Beast stays out of the public headers.
add_library(behave_net STATIC src/udp_audio.cpp src/http_server.cpp src/http_util.cpp src/udp_frames.cpp src/udp_ingest.cpp
                              src/greta_zmq.cpp src/vmc.cpp src/paced_sender.cpp src/server_context.cpp
                              src/hub.cpp src/ws_session.cpp src/subscriber_session.cpp src/ingest_session.cpp
                              src/http_session.cpp src/listener.cpp src/greta_asap.cpp src/addresses.cpp
                              src/net_schema.cpp)
add_library(behave::net ALIAS behave_net)
target_include_directories(behave_net PUBLIC include PRIVATE src)
target_link_libraries(behave_net PUBLIC behave_defaults behave::behaviour behave::formats behave::common Boost::boost Threads::Threads
                                 PRIVATE spdlog::spdlog PkgConfig::ZMQ nlohmann_json::nlohmann_json)
