#include "behave/net/udp_ingest.hpp"

#include "behave/net/bind_error.hpp"
#include "behave/net/net_schema.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <linux/sock_diag.h>
#include <sys/socket.h>
#include <cmath>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <spdlog/logger.h>
#include <stdexcept>
#include <unordered_set>
#include <vector>

#include "behave/net/udp_frames.hpp"  // parse_host_port, RateLimitedLog

namespace behave::net {

namespace asio = boost::asio;
using udp = asio::ip::udp;

namespace {

constexpr std::array<std::string_view, kNumUdpIngestResults> kResultNames = {
    "ok",        "bad_length",   "bad_magic",        "bad_version",    "bad_format",    "bad_channels",
    "bad_flags", "bad_stream_id", "bad_rate",        "bad_reserved",   "bad_first_sample", "changed_params",
    "nonfinite", "late",         "duplicate",        "too_many_streams"};
static_assert(kResultNames.back() == "too_many_streams", "one name per UdpIngestResult");

constexpr std::size_t kSeqWindow = 1024;     // recent seqs remembered per epoch (duplicates)
constexpr std::size_t kClosedMemory = 256;   // closed stream ids remembered (epochs, stragglers)
constexpr std::uint64_t kMaxFirstSample = std::uint64_t(1) << 62;

std::size_t idx(UdpIngestResult r) { return static_cast<std::size_t>(r); }

}  // namespace

std::string_view result_name(UdpIngestResult r) {
  const auto i = idx(r);
  return i < kResultNames.size() ? kResultNames[i] : std::string_view("unknown");
}

UdpIngestResult classify_parse_error(const std::string& e) {
  // parse_udp_audio names the field by its byte offset ("byte 6: channels …"); size errors start
  // with the datagram length ("12 bytes: …").
  static const std::array<std::pair<std::string_view, UdpIngestResult>, 9> kByField = {{
      {"byte 0:", UdpIngestResult::bad_magic},
      {"byte 4:", UdpIngestResult::bad_version},
      {"byte 5:", UdpIngestResult::bad_format},
      {"byte 6:", UdpIngestResult::bad_channels},
      {"byte 7:", UdpIngestResult::bad_flags},
      {"byte 8:", UdpIngestResult::bad_stream_id},
      {"byte 16:", UdpIngestResult::bad_rate},
      {"byte 20:", UdpIngestResult::bad_length},
      {"byte 22:", UdpIngestResult::bad_reserved},
  }};
  for (const auto& [prefix, r] : kByField)
    if (e.compare(0, prefix.size(), prefix) == 0) return r;
  return UdpIngestResult::bad_length;
}

std::string validate(const UdpIngestConfig& c) { return schema_error(udp_in_schema(), c); }

// ---------------------------------------------------------------------------------------------
// Engine

struct UdpIngestEngine::Impl {
  struct Pending {
    std::vector<float> mono;
    Clock::time_point arrived;
  };

  // The last kSeqWindow seqs of an epoch.
  struct SeqSet {
    std::unordered_set<std::uint32_t> set;
    std::deque<std::uint32_t> order;
    bool contains(std::uint32_t s) const { return set.count(s) != 0; }
    void insert(std::uint32_t s) {
      if (!set.insert(s).second) return;
      order.push_back(s);
      if (order.size() > kSeqWindow) {
        set.erase(order.front());
        order.pop_front();
      }
    }
    void clear() {
      set.clear();
      order.clear();
    }
  };

  struct Stream {
    std::uint32_t id = 0;
    std::string name;
    std::uint64_t epoch = 0;
    PcmFormat format = PcmFormat::s16le;
    std::uint8_t channels = 1;
    std::uint32_t rate = 0;
    std::uint64_t max_gap = 0;  // samples
    std::uint64_t origin = 0;   // sender index of the epoch's sample 0
    std::uint64_t next = 0;     // sender index of the next sample to deliver
    std::vector<std::uint8_t> start_datagram;  // the epoch's START, while it is the only packet
    std::map<std::uint64_t, Pending> pending;  // by first_sample, all > next… or overlapping it
    Clock::time_point last_packet{};
    bool ending = false;
    std::uint64_t end_at = 0;
    Clock::time_point end_arrived{};
    SeqSet seen;
  };

  struct Closed {
    std::uint64_t epoch = 0;
    std::uint64_t end_at = 0;
    Clock::time_point when{};
    bool by_end = false;
  };

  Impl(const UdpIngestConfig& c, UdpIngestCallbacks callbacks, std::shared_ptr<spdlog::logger> l)
      : cfg(c), cb(std::move(callbacks)), log(std::move(l)) {
    jitter = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(cfg.jitter_ms));
    idle = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(cfg.idle_s));
  }

  UdpIngestConfig cfg;
  UdpIngestCallbacks cb;
  std::shared_ptr<spdlog::logger> log;
  Clock::duration jitter{}, idle{};
  std::map<std::uint32_t, Stream> streams;
  std::map<std::uint32_t, Closed> closed;
  std::vector<float> mono;  // conversion scratch
  std::array<std::atomic<std::uint64_t>, kNumUdpIngestResults> counts{};
  std::atomic<std::uint64_t> concealed{0}, started{0}, open{0};
  std::array<RateLimitedLog, kNumUdpIngestResults> logs;
  RateLimitedLog gap_log;

  UdpIngestResult count(UdpIngestResult r) {
    ++counts[idx(r)];
    return r;
  }
  UdpIngestResult drop(UdpIngestResult r, std::string_view from, const std::string& why) {
    count(r);
    if (auto m = logs[idx(r)].pass("udp_in: " + std::string(from) + ": dropped (" + std::string(result_name(r)) +
                                   "): " + why))
      log->warn(*m);
    return r;
  }

  void emit(Stream& s, const float* p, std::size_t n) {
    if (n && cb.on_audio) cb.on_audio(s.name, p, n);
  }
  void conceal(Stream& s, std::uint64_t n) {
    static const std::array<float, 4096> kZeros{};
    s.next += n;
    concealed += n;
    while (n) {
      const std::size_t k = static_cast<std::size_t>(std::min<std::uint64_t>(n, kZeros.size()));
      emit(s, kZeros.data(), k);
      n -= k;
    }
  }
  // Delivers the buffered packets that continue at `next`.
  void deliver_contiguous(Stream& s) {
    while (!s.pending.empty() && s.pending.begin()->first <= s.next) {
      auto it = s.pending.begin();
      const std::uint64_t first = it->first, size = it->second.mono.size();
      if (first + size > s.next) {
        const std::size_t off = static_cast<std::size_t>(s.next - first);
        emit(s, it->second.mono.data() + off, static_cast<std::size_t>(size) - off);
        s.next = first + size;
      }
      s.pending.erase(it);
    }
  }
  // Conceals holes whose jitter delay has passed (all of them when `force`).
  void drain(Stream& s, Clock::time_point now, bool force) {
    for (;;) {
      deliver_contiguous(s);
      if (s.ending && s.next >= s.end_at) return;
      if (!s.pending.empty()) {
        if (force || now >= s.pending.begin()->second.arrived + jitter) {
          conceal(s, s.pending.begin()->first - s.next);
          continue;
        }
      } else if (s.ending && s.next < s.end_at && !force && now >= s.end_arrived + jitter) {
        conceal(s, s.end_at - s.next);
      }
      return;
    }
  }

  void remember_closed(const Stream& s, Clock::time_point now, bool by_end) {
    if (closed.size() >= kClosedMemory && !closed.count(s.id)) {
      auto oldest = std::min_element(closed.begin(), closed.end(),
                                     [](const auto& a, const auto& b) { return a.second.when < b.second.when; });
      closed.erase(oldest);
    }
    closed[s.id] = Closed{s.epoch, s.next, now, by_end};
  }

  // Delivers what is buffered and calls on_end.
  void finish_epoch(Stream& s, const std::string& reason) {
    drain(s, Clock::time_point{}, true);
    if (cb.on_end) cb.on_end(s.name, reason);
  }

  void start_epoch(Stream& s, std::uint64_t epoch, const UdpAudioHeader& h, std::uint64_t origin,
                   Clock::time_point now) {
    s.epoch = epoch;
    s.format = h.format;
    s.channels = h.channels;
    s.rate = h.sample_rate;
    s.max_gap = static_cast<std::uint64_t>(std::llround(cfg.max_gap_s * h.sample_rate));
    s.origin = origin;
    s.next = origin;
    s.start_datagram.clear();
    s.pending.clear();
    s.ending = false;
    s.end_at = 0;
    s.seen.clear();
    s.last_packet = now;
    ++started;
    if (cb.on_start) cb.on_start(s.name, s.epoch, s.rate);
  }

  // Converts the payload to mono; false on a non-finite f32 sample.
  bool to_mono(const UdpAudioPacket& p) {
    const auto& h = p.header;
    const std::size_t n = h.sample_count, ch = h.channels;
    mono.resize(n);
    if (h.format == PcmFormat::s16le) {
      for (std::size_t i = 0; i < n; ++i) {
        double sum = 0;
        for (std::size_t c = 0; c < ch; ++c) {
          const std::uint8_t* b = p.payload + 2 * (i * ch + c);
          const auto q = static_cast<std::int16_t>(static_cast<std::uint16_t>(b[0] | (b[1] << 8)));
          sum += static_cast<float>(q) / 32767.0f;
        }
        mono[i] = ch == 1 ? static_cast<float>(sum) : static_cast<float>(sum / static_cast<double>(ch));
      }
    } else {
      for (std::size_t i = 0; i < n; ++i) {
        double sum = 0;
        for (std::size_t c = 0; c < ch; ++c) {
          const std::uint8_t* b = p.payload + 4 * (i * ch + c);
          const std::uint32_t u = static_cast<std::uint32_t>(b[0]) | (static_cast<std::uint32_t>(b[1]) << 8) |
                                  (static_cast<std::uint32_t>(b[2]) << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
          const float f = std::bit_cast<float>(u);
          if (!std::isfinite(f)) return false;
          sum += f;
        }
        mono[i] = ch == 1 ? static_cast<float>(sum) : static_cast<float>(sum / static_cast<double>(ch));
      }
    }
    return true;
  }

  // Places an accepted packet of stream `s`. Returns ok, late or duplicate.
  UdpIngestResult place(Stream& s, const UdpAudioHeader& h, Clock::time_point now, std::string_view from) {
    const bool end_flag = (h.flags & kUdpFlagEnd) != 0;
    if (s.seen.contains(h.seq))
      return drop(UdpIngestResult::duplicate, from, s.name + " seq " + std::to_string(h.seq) + " already received");
    const std::uint64_t first = h.first_sample, last = first + h.sample_count;
    bool late = h.sample_count > 0 && last <= s.next;
    if (s.ending && first >= s.end_at && h.sample_count > 0) late = true;  // after END
    if (late && !(end_flag && !s.ending))
      return drop(UdpIngestResult::late, from,
                  s.name + " samples " + std::to_string(first) + "+" + std::to_string(h.sample_count) +
                      " arrived after sample " + std::to_string(s.next) + " was delivered");
    if (h.sample_count > 0 && !late) {
      auto nx = s.pending.lower_bound(first);
      bool overlap = nx != s.pending.end() && nx->first < last;
      if (nx != s.pending.begin()) {
        auto pv = std::prev(nx);
        overlap = overlap || pv->first + pv->second.mono.size() > first;
      }
      if (overlap)
        return drop(UdpIngestResult::duplicate, from,
                    s.name + " samples " + std::to_string(first) + "+" + std::to_string(h.sample_count) +
                        " overlap a buffered packet");
      s.pending.emplace(first, Pending{mono, now});
    }
    s.seen.insert(h.seq);
    s.last_packet = now;
    if (end_flag && !s.ending) {
      s.ending = true;
      s.end_at = late ? s.next : std::max(last, s.next);
      s.end_arrived = now;
    }
    return count(UdpIngestResult::ok);
  }

  void close_stream(std::map<std::uint32_t, Stream>::iterator it, Clock::time_point now, const std::string& reason) {
    drain(it->second, Clock::time_point{}, true);
    remember_closed(it->second, now, reason == "stop");
    const std::string name = std::move(it->second.name);
    streams.erase(it);
    open = streams.size();  // before on_end, so stats() agree with what the callback saw
    if (cb.on_end) cb.on_end(name, reason);
  }

  // Finishes an ENDed stream whose data is complete.
  void maybe_finish(std::map<std::uint32_t, Stream>::iterator it, Clock::time_point now) {
    Stream& s = it->second;
    if (s.ending && s.next >= s.end_at) close_stream(it, now, "stop");
  }

  UdpIngestResult on_datagram(const std::uint8_t* data, std::size_t size, Clock::time_point now, std::string_view from) {
    UdpAudioPacket p;
    if (std::string e = parse_udp_audio(data, size, p); !e.empty())
      return drop(classify_parse_error(e), from, e);
    const UdpAudioHeader& h = p.header;
    if (h.first_sample >= kMaxFirstSample)
      return drop(UdpIngestResult::bad_first_sample, from,
                  "byte 24: first_sample " + std::to_string(h.first_sample) + ", must be below 2^62");
    if (!to_mono(p))
      return drop(UdpIngestResult::nonfinite, from, "stream " + std::to_string(h.stream_id) + " seq " +
                                                        std::to_string(h.seq) + ": non-finite f32 sample");
    const bool start_flag = (h.flags & kUdpFlagStart) != 0;
    auto it = streams.find(h.stream_id);
    if (it == streams.end()) {
      auto cl = closed.find(h.stream_id);
      const bool recent_end = cl != closed.end() && cl->second.by_end && now - cl->second.when < idle;
      if (!start_flag && recent_end && h.first_sample < cl->second.end_at)
        return drop(UdpIngestResult::late, from,
                    "udp-" + std::to_string(h.stream_id) + " straggler after END (seq " + std::to_string(h.seq) + ")");
      if (h.sample_count == 0) return count(UdpIngestResult::ok);  // END of nothing: ignored
      if (streams.size() >= cfg.max_streams)
        return drop(UdpIngestResult::too_many_streams, from,
                    "stream " + std::to_string(h.stream_id) + ": udp_in.max_streams = " +
                        std::to_string(cfg.max_streams) + " streams are open");
      const std::uint64_t epoch = cl != closed.end() ? cl->second.epoch + 1 : 1;
      if (cl != closed.end()) closed.erase(cl);
      it = streams.emplace(h.stream_id, Stream{}).first;
      open = streams.size();
      Stream& s = it->second;
      s.id = h.stream_id;
      s.name = "udp-" + std::to_string(h.stream_id);
      const auto max_gap = static_cast<std::uint64_t>(std::llround(cfg.max_gap_s * h.sample_rate));
      const std::uint64_t origin = (!start_flag && h.first_sample <= max_gap) ? 0 : h.first_sample;
      start_epoch(s, epoch, h, origin, now);
    } else {
      Stream& s = it->second;
      if (start_flag) {
        // The network repeating the epoch's START datagram before anything else of the epoch came
        // is a duplicate (harmless if it was in fact a restart: its later seqs are still unseen);
        // any other START is the sender restarting.
        if (s.seen.order.size() == 1 && s.seen.contains(h.seq) && s.start_datagram.size() == size &&
            std::equal(data, data + size, s.start_datagram.begin()))
          return drop(UdpIngestResult::duplicate, from, s.name + " START seq " + std::to_string(h.seq) + " repeated");
        finish_epoch(s, "stop");
        start_epoch(s, s.epoch + 1, h, h.first_sample, now);
      } else if (h.format != s.format || h.channels != s.channels || h.sample_rate != s.rate) {
        return drop(UdpIngestResult::changed_params, from,
                    s.name + " seq " + std::to_string(h.seq) + ": format/channels/sample_rate " +
                        std::to_string(static_cast<int>(h.format)) + "/" + std::to_string(h.channels) + "/" +
                        std::to_string(h.sample_rate) + " differ from the stream's " +
                        std::to_string(static_cast<int>(s.format)) + "/" + std::to_string(s.channels) + "/" +
                        std::to_string(s.rate) + " (send START to change them)");
      } else if (h.first_sample > s.next + s.max_gap) {
        if (auto m = gap_log.pass("udp_in: " + std::string(from) + ": " + s.name + " jumped from sample " +
                                  std::to_string(s.next) + " to " + std::to_string(h.first_sample) +
                                  " (over udp_in.max_gap_s): new epoch"))
          log->info(*m);
        finish_epoch(s, "gap");
        start_epoch(s, s.epoch + 1, h, h.first_sample, now);
      }
    }
    Stream& s = it->second;
    const UdpIngestResult r = place(s, h, now, from);
    if (r == UdpIngestResult::ok && start_flag) s.start_datagram.assign(data, data + size);
    else if (s.seen.order.size() > 1) s.start_datagram.clear();
    drain(s, now, false);
    maybe_finish(it, now);
    return r;
  }

  void service(Clock::time_point now) {
    for (auto it = streams.begin(); it != streams.end();) {
      auto cur = it++;
      Stream& s = cur->second;
      drain(s, now, false);
      if (s.ending && s.next >= s.end_at)
        close_stream(cur, now, "stop");
      else if (now - s.last_packet >= idle)
        close_stream(cur, now, "idle");
    }
  }

  Clock::time_point next_deadline() const {
    auto d = Clock::time_point::max();
    for (const auto& [id, s] : streams) {
      d = std::min(d, s.last_packet + idle);
      if (!s.pending.empty()) d = std::min(d, s.pending.begin()->second.arrived + jitter);
      else if (s.ending) d = std::min(d, s.end_arrived + jitter);
    }
    return d;
  }

  void end_all(const std::string& reason) {
    while (!streams.empty()) close_stream(streams.begin(), Clock::now(), reason);
  }

  UdpIngestStats stats() const {
    UdpIngestStats st;
    for (std::size_t i = 0; i < kNumUdpIngestResults; ++i) st.packets[i] = counts[i].load();
    st.concealed_samples = concealed.load();
    st.streams_started = started.load();
    st.open_streams = open.load();
    return st;
  }
};

UdpIngestEngine::UdpIngestEngine(const UdpIngestConfig& cfg, UdpIngestCallbacks cb,
                                 std::shared_ptr<spdlog::logger> log) {
  if (std::string e = validate(cfg); !e.empty()) throw std::invalid_argument(e);
  if (!log) log = std::make_shared<spdlog::logger>("net.udp_in", spdlog::sinks_init_list{});
  impl_ = std::make_unique<Impl>(cfg, std::move(cb), std::move(log));
}
UdpIngestEngine::~UdpIngestEngine() = default;

UdpIngestResult UdpIngestEngine::on_datagram(const std::uint8_t* data, std::size_t size, Clock::time_point now,
                                             std::string_view from) {
  return impl_->on_datagram(data, size, now, from);
}
void UdpIngestEngine::service(Clock::time_point now) { impl_->service(now); }
UdpIngestEngine::Clock::time_point UdpIngestEngine::next_deadline() const { return impl_->next_deadline(); }
void UdpIngestEngine::end_all(const std::string& reason) { impl_->end_all(reason); }
UdpIngestStats UdpIngestEngine::stats() const { return impl_->stats(); }

// ---------------------------------------------------------------------------------------------
// Socket

struct UdpIngest::Impl : std::enable_shared_from_this<Impl> {
  using Clock = UdpIngestEngine::Clock;

  Impl(asio::io_context& io, const UdpIngestConfig& cfg, UdpIngestCallbacks cb, std::shared_ptr<spdlog::logger> l)
      : log(l ? l : std::make_shared<spdlog::logger>("net.udp_in", spdlog::sinks_init_list{})),
        engine(cfg, std::move(cb), log),
        strand(asio::make_strand(io)), sock(strand), timer(strand) {}

  std::shared_ptr<spdlog::logger> log;
  UdpIngestEngine engine;
  asio::strand<asio::io_context::executor_type> strand;
  udp::socket sock;
  asio::steady_timer timer;
  std::vector<std::uint8_t> buf = std::vector<std::uint8_t>(65536);
  udp::endpoint from;
  std::uint16_t bound_port = 0;
  std::size_t rcvbuf_wanted = 0, rcvbuf = 0;
  // The socket's fd for kernel_drops() from other threads; -1 once closed (under fd_mu), the last
  // count kept.
  mutable std::mutex fd_mu;
  int fd = -1;
  mutable std::uint64_t last_drops = 0;
  bool stopped = false;  // strand only
  std::atomic<bool> stop_requested{false};
  Clock::time_point armed = Clock::time_point::max();
  std::uint64_t gen = 0;
  RateLimitedLog recv_log;

  std::uint64_t kernel_drops_locked() const {  // under fd_mu
    if (fd < 0) return last_drops;
    std::uint32_t mem[SK_MEMINFO_VARS] = {};
    socklen_t len = sizeof mem;
    if (::getsockopt(fd, SOL_SOCKET, SO_MEMINFO, mem, &len) == 0 && len >= sizeof(std::uint32_t) * (SK_MEMINFO_DROPS + 1))
      last_drops = mem[SK_MEMINFO_DROPS];
    return last_drops;
  }

  void receive() {
    sock.async_receive_from(asio::buffer(buf), from,
                            [self = shared_from_this()](const boost::system::error_code& ec, std::size_t n) {
                              self->on_receive(ec, n);
                            });
  }

  void on_receive(const boost::system::error_code& ec, std::size_t n) {
    if (stopped) return;
    if (ec) {
      if (ec == asio::error::operation_aborted || !sock.is_open()) return;
      if (auto m = recv_log.pass("udp_in: receive failed: " + ec.message())) log->warn(*m);
    } else {
      const std::string peer = from.address().to_string() + ":" + std::to_string(from.port());
      engine.on_datagram(buf.data(), n, Clock::now(), peer);
      rearm();
    }
    receive();
  }

  void rearm() {
    const auto d = engine.next_deadline();
    if (d == armed) return;
    armed = d;
    ++gen;
    if (d == Clock::time_point::max()) {
      timer.cancel();
      return;
    }
    timer.expires_at(d);
    timer.async_wait([self = shared_from_this(), g = gen](const boost::system::error_code& ec) {
      if (ec || self->stopped || g != self->gen) return;
      self->armed = Clock::time_point::max();
      self->engine.service(Clock::now());
      self->rearm();
    });
  }
};

UdpIngest::UdpIngest(asio::io_context& io, const UdpIngestConfig& cfg, UdpIngestCallbacks cb,
                     std::shared_ptr<spdlog::logger> log) {
  impl_ = std::make_shared<Impl>(io, cfg, std::move(cb), std::move(log));  // validates cfg
  std::string host;
  std::uint16_t port = 0;
  (void)parse_host_port(cfg.bind, host, port, true);
  const udp::endpoint ep(asio::ip::make_address(host), port);
  boost::system::error_code ec;
  impl_->sock.open(ep.protocol(), ec);
  if (!ec) impl_->sock.bind(ep, ec);
  if (ec) throw BindError("udp_in.bind = \"" + cfg.bind + "\": cannot bind: " + ec.message());
  impl_->bound_port = impl_->sock.local_endpoint().port();
  // A receive buffer that holds the configured jitter at max_streams: datagrams the I/O thread
  // is late to read wait there instead of being dropped by the kernel.
  const double hold_s = std::max(cfg.jitter_ms, 100) / 1000.0;
  impl_->rcvbuf_wanted = std::max<std::size_t>(
      212992, static_cast<std::size_t>(static_cast<double>(cfg.max_streams) * 50.0 * 2048.0 * hold_s));
  impl_->rcvbuf_wanted = std::min<std::size_t>(impl_->rcvbuf_wanted, 256u << 20);
  const int fd = impl_->sock.native_handle();
  {
    std::lock_guard<std::mutex> l(impl_->fd_mu);
    impl_->fd = fd;
  }
  const int want = static_cast<int>(impl_->rcvbuf_wanted);
  if (::setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &want, sizeof want) != 0)
    (void)::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &want, sizeof want);
  int got = 0;
  socklen_t len = sizeof got;
  if (::getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &got, &len) == 0) impl_->rcvbuf = static_cast<std::size_t>(got) / 2;  // Linux reports it doubled
  if (impl_->rcvbuf + 4096 < impl_->rcvbuf_wanted)
    impl_->log->warn("udp_in: receive buffer {} KiB, short of the {} KiB that {} streams need for {:.0f} ms (raise "
                     "net.core.rmem_max, or run with CAP_NET_ADMIN); datagrams beyond it are dropped by the kernel (counted)",
                     impl_->rcvbuf / 1024, impl_->rcvbuf_wanted / 1024, cfg.max_streams, hold_s * 1000);
  else
    impl_->log->info("udp_in: receive buffer {} KiB ({} streams for {:.0f} ms)", impl_->rcvbuf / 1024, cfg.max_streams,
                     hold_s * 1000);
  asio::post(impl_->strand, [self = impl_] {
    if (!self->stopped) self->receive();
  });
}

UdpIngest::~UdpIngest() { stop(); }

std::uint16_t UdpIngest::port() const { return impl_->bound_port; }

void UdpIngest::stop() {
  if (!impl_ || impl_->stop_requested.exchange(true)) return;
  asio::post(impl_->strand, [self = impl_] {
    if (self->stopped) return;
    self->engine.end_all("shutdown");
    self->stopped = true;
    self->timer.cancel();
    boost::system::error_code ec;
    {
      std::lock_guard<std::mutex> l(self->fd_mu);
      (void)self->kernel_drops_locked();
      self->fd = -1;
      self->sock.close(ec);
    }
  });
}

UdpIngestStats UdpIngest::stats() const { return impl_->engine.stats(); }

std::size_t UdpIngest::receive_buffer_wanted() const { return impl_->rcvbuf_wanted; }
std::size_t UdpIngest::receive_buffer_bytes() const { return impl_->rcvbuf; }

std::uint64_t UdpIngest::kernel_drops() const {
  std::lock_guard<std::mutex> l(impl_->fd_mu);
  return impl_->kernel_drops_locked();
}

}  // namespace behave::net
