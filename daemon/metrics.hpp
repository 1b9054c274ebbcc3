// The daemon's counters, gauges and histograms, rendered in the Prometheus text format
// (version 0.0.4) for GET /metrics. Labels are source kinds (mic / ws / udp / file) or output
// names, never stream ids (protocols.md §2.5).
// Thread safety: every method may be called from any thread (one mutex; the hot path adds a
// few numbers per frame).
#pragma once

#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace behave::daemon {

class Metrics {
 public:
  Metrics();
  // name{label="value"} += v. `help` is recorded the first time a name is seen.
  void add(const std::string& name, const std::string& labels, double v, const char* help = "");
  void set(const std::string& name, const std::string& labels, double v, const char* help = "");
  // Histogram observation (seconds); buckets are fixed per name at first use.
  void observe(const std::string& name, double seconds, const char* help = "");
  double value(const std::string& name, const std::string& labels) const;
  std::string text() const;

 private:
  struct Hist {
    std::vector<double> bounds, counts;
    double sum = 0, count = 0;
  };
  mutable std::mutex mu_;
  std::map<std::string, std::map<std::string, double>> counters_, gauges_;
  std::map<std::string, Hist> hists_;
  std::map<std::string, std::string> help_;
};

}  // namespace behave::daemon
