#include "metrics.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>

namespace behave::daemon {

namespace {
std::string fmt(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}
}  // namespace

Metrics::Metrics() = default;

void Metrics::add(const std::string& name, const std::string& labels, double v, const char* help) {
  std::lock_guard<std::mutex> l(mu_);
  counters_[name][labels] += v;
  if (*help && !help_.count(name)) help_[name] = help;
}

void Metrics::set(const std::string& name, const std::string& labels, double v, const char* help) {
  std::lock_guard<std::mutex> l(mu_);
  gauges_[name][labels] = v;
  if (*help && !help_.count(name)) help_[name] = help;
}

void Metrics::observe(const std::string& name, double s, const char* help) {
  std::lock_guard<std::mutex> l(mu_);
  Hist& h = hists_[name];
  if (h.bounds.empty()) {
    h.bounds = {0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.75, 1.0, 2.0, 5.0};
    h.counts.assign(h.bounds.size(), 0.0);
  }
  for (std::size_t i = 0; i < h.bounds.size(); ++i)
    if (s <= h.bounds[i]) h.counts[i] += 1;
  h.sum += s;
  h.count += 1;
  if (*help && !help_.count(name)) help_[name] = help;
}

double Metrics::value(const std::string& name, const std::string& labels) const {
  std::lock_guard<std::mutex> l(mu_);
  for (const auto* m : {&counters_, &gauges_}) {
    const auto it = m->find(name);
    if (it != m->end()) {
      const auto jt = it->second.find(labels);
      if (jt != it->second.end()) return jt->second;
    }
  }
  return 0.0;
}

std::string Metrics::text() const {
  std::lock_guard<std::mutex> l(mu_);
  std::ostringstream o;
  auto head = [&](const std::string& n, const char* type) {
    const auto h = help_.find(n);
    if (h != help_.end()) o << "# HELP " << n << " " << h->second << "\n";
    o << "# TYPE " << n << " " << type << "\n";
  };
  for (const auto& [n, series] : counters_) {
    head(n, "counter");
    for (const auto& [lab, v] : series) o << n << (lab.empty() ? "" : "{" + lab + "}") << " " << fmt(v) << "\n";
  }
  for (const auto& [n, series] : gauges_) {
    head(n, "gauge");
    for (const auto& [lab, v] : series) o << n << (lab.empty() ? "" : "{" + lab + "}") << " " << fmt(v) << "\n";
  }
  // The process's own, under Prometheus's standard names (the load driver reads them).
  {
    rusage ru{};
    ::getrusage(RUSAGE_SELF, &ru);
    const double cpu = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                       1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
    o << "# HELP process_cpu_seconds_total User and system CPU time of the daemon\n# TYPE process_cpu_seconds_total counter\n"
      << "process_cpu_seconds_total " << fmt(cpu) << "\n";
    long pages_total = 0, pages_rss = 0;
    std::ifstream statm("/proc/self/statm");
    if (statm >> pages_total >> pages_rss)
      o << "# HELP process_resident_memory_bytes Resident memory of the daemon\n# TYPE process_resident_memory_bytes gauge\n"
        << "process_resident_memory_bytes " << fmt(static_cast<double>(pages_rss) * static_cast<double>(::sysconf(_SC_PAGESIZE)))
        << "\n";
  }
  for (const auto& [n, h] : hists_) {
    head(n, "histogram");
    for (std::size_t i = 0; i < h.bounds.size(); ++i) o << n << "_bucket{le=\"" << fmt(h.bounds[i]) << "\"} " << fmt(h.counts[i]) << "\n";
    o << n << "_bucket{le=\"+Inf\"} " << fmt(h.count) << "\n" << n << "_sum " << fmt(h.sum) << "\n" << n << "_count " << fmt(h.count) << "\n";
  }
  return o.str();
}

}  // namespace behave::daemon
