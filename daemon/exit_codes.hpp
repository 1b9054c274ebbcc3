// behaved's exit statuses: one per kind of start-up failure, so that a service manager (and a
// person) can tell a bad configuration from a busy port (systemd/behaved.service does not restart
// on the statuses that a restart cannot cure). Listed in `behaved --help` and the README.
#pragma once

namespace behave::daemon {

enum ExitCode : int {
  kExitOk = 0,       // stopped by SIGINT/SIGTERM after draining, or a command like --check-config succeeded
  kExitFailure = 1,  // any other failure (e.g. csv_out.dir cannot be created)
  kExitUsage = 2,    // the command line
  kExitConfig = 3,   // the configuration file or a value in it
  kExitModel = 4,    // the model bundle (missing, damaged, or not usable with the configuration)
  kExitAudio = 5,    // the audio source (no such input device, it cannot be opened, an unreadable file)
  kExitBind = 6,     // an address to listen on (HTTP/WebSocket, UDP ingest, Greta ZeroMQ) cannot be bound
};

inline constexpr const char* kExitCodesHelp =
    "Exit status: 0 after SIGINT/SIGTERM (or a successful --check-config); 1 another failure; 2 a usage error;\n"
    "3 a configuration error; 4 a model bundle error; 5 an audio source error (device or file);\n"
    "6 an address cannot be bound (HTTP/WebSocket, UDP ingest, Greta ZeroMQ).";

}  // namespace behave::daemon
