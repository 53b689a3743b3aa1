// oacfw remote-controller protocol, version 1: a header-only C++17 server for a controller
// that oacfw benchmarks from another process (`+controller=remote`).  See docs/remote.md
// for the wire format (the field tables of oacfw/remote/wire.py) and
// sdk/cpp/examples/dls_damper for a complete controller.
//
//   class MyLaw : public oacfw::remote::Controller { ... };
//   int main(int argc, char** argv) {
//     return oacfw::remote::serve(oacfw::remote::endpoint_from(argc, argv),
//         [](const nlohmann::json& params, double dt) { return std::make_unique<MyLaw>(params, dt); });
//   }
//
// Transports: unix:///path (Unix-domain SOCK_SEQPACKET) and tcp://127.0.0.1:PORT (loopback);
// over a Unix socket, oacfw may offer shared memory in HELLO (controller.shared_memory=true):
// the session's messages then go through a region in /dev/shm, both ends spinning
// (oacfw/remote/shm.py has the layout).
// Dependencies: POSIX sockets, nlohmann/json (Debian: nlohmann-json3-dev) for the handshake.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <iostream>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "oacfw/remote.hpp: the wire is little-endian float64; this host is not little-endian"
#endif

namespace oacfw::remote {

constexpr std::uint16_t kProtocolVersion = 1;
constexpr std::size_t kHeaderSize = 16;
constexpr std::uint32_t kMaxBody = 1u << 24;

enum class MsgType : std::uint16_t {
  Hello = 1, Welcome = 2, Reset = 3, Ready = 4, Step = 5, Command = 6, Bye = 7, Error = 8
};

/// oacfw.types.SolveStatus
enum class SolveStatus : int {
  Solved = 0, MaxIter = 1, Infeasible = 2, Numerics = 3, Fallback = 4, NotApplicable = 5
};

/// RESET: the episode's first state and its obstacles (pointers into the message; valid
/// during the call).  Arrays are row-major float64: [m], [rad], [m/s], [rad/s].
struct ResetInput {
  double t = 0;
  const double* q = nullptr;   // (7)
  const double* qd = nullptr;  // (7)
  int n_obstacles = 0;         // N, fixed for the episode
  const double* obs_position = nullptr;  // (N, 3), NaN rows when not visible
  const double* obs_velocity = nullptr;  // (N, 3), NaN rows when unknown
  const double* obs_radius = nullptr;    // (N)
  const double* obs_visible = nullptr;   // (N), 0 or 1
};

/// STEP: one control step's inputs (pointers into the message; valid during the call).
struct StepInput {
  std::uint32_t step = 0;
  double t = 0, dt = 0;                   // [s]
  const double* q = nullptr;              // (7) [rad]
  const double* qd = nullptr;             // (7) [rad/s]
  const double* ref_position = nullptr;   // (3) [m]
  const double* ref_rotation = nullptr;   // (3, 3) row-major
  const double* ref_linear_velocity = nullptr;   // (3) [m/s]
  const double* ref_angular_velocity = nullptr;  // (3) [rad/s]
  int task_dim = 3;                       // 3 = position task, 6 = pose task
  double position_gain = 0, orientation_gain = 0;  // Kp, Ko of eq. (3) [1/s]
  int n_obstacles = 0;
  const double* obs_position = nullptr;   // (N, 3) [m]
  const double* obs_velocity = nullptr;   // (N, 3) [m/s]
  const double* obs_radius = nullptr;     // (N) [m]
  const double* obs_visible = nullptr;    // (N) 0/1
  // --- present when Controller::wants_kinematics() (else nullptr) ---
  const double* ee_position = nullptr;    // (3) [m]
  const double* ee_rotation = nullptr;    // (3, 3)
  const double* ee_jacobian = nullptr;    // (6, 7) row-major, LOCAL_WORLD_ALIGNED
  const double* qd_lower = nullptr;       // (7) eq. (2) bounds [rad/s]
  const double* qd_upper = nullptr;       // (7)
  const double* closest_distance = nullptr;  // (N) [m], inf when not visible
  const double* closest_point = nullptr;     // (N, 3) [m]
  const double* closest_normal = nullptr;    // (N, 3) unit, towards the obstacle
  const double* closest_link = nullptr;      // (N) joint index, -1 when not visible
  const double* closest_jacobian = nullptr;  // (N, 3, 7) row-major [m/rad]
};

/// One control point of the diagnostics (oacfw.types.ControlPoints, one slot).
struct ControlPoint {
  int link = -1;                 // Pinocchio joint index of its body; -1 = unused slot
  double position[3] = {0, 0, 0};   // [m]
  double direction[3] = {0, 0, 0};  // unit, away from the obstacle
  double magnitude = 0;          // [m/s]
  double distance = std::numeric_limits<double>::infinity();  // [m]
  int obstacle = -1;
  bool active = false;
};

/// COMMAND: what the controller answers (reset to these defaults before every step).
struct Command {
  double qd[7] = {0, 0, 0, 0, 0, 0, 0};  // [rad/s]
  SolveStatus status = SolveStatus::NotApplicable;
  int iterations = 0, n_rows = 0, n_rows_active = 0;
  bool bounds_active[7] = {false, false, false, false, false, false, false};
  std::vector<ControlPoint> points;  // exactly K (the value reset() returned)
};

/// A controller: one instance per oacfw session (connection).
class Controller {
 public:
  virtual ~Controller() = default;
  virtual std::string name() const = 0;     // recorded in oacfw's result.json
  virtual std::string version() const = 0;
  /// true: every STEP carries oacfw's EE Jacobian, eq. (2) bounds and closest points
  virtual bool wants_kinematics() const { return false; }
  /// Start an episode; return K, the number of control-point slots.
  virtual int reset(const ResetInput&) { return 0; }
  virtual void step(const StepInput& in, Command& out) = 0;
};

/// (params sent by oacfw in HELLO, control period [s]) -> a controller
using Factory = std::function<std::unique_ptr<Controller>(const nlohmann::json&, double)>;

namespace detail {

struct Endpoint {
  bool tcp = false;
  std::string path, host;
  int port = 0;
};

inline Endpoint parse(const std::string& text) {
  Endpoint ep;
  if (text.rfind("unix:///", 0) == 0) {
    ep.path = text.substr(7);
    if (ep.path.size() > 107) throw std::runtime_error("unix socket path longer than 107 bytes");
    return ep;
  }
  if (text.rfind("tcp://127.", 0) == 0) {
    auto colon = text.rfind(':');
    ep.tcp = true;
    ep.host = text.substr(6, colon - 6);
    ep.port = std::atoi(text.c_str() + colon + 1);
    if (ep.port > 0 && ep.port < 65536) return ep;
  }
  throw std::runtime_error("endpoint '" + text +
                           "': expected unix:///absolute/path or tcp://127.0.0.1:PORT");
}

inline void put_header(char* p, MsgType type, std::uint32_t step, std::uint32_t length,
                       std::uint16_t version = kProtocolVersion) {
  std::memcpy(p, "OACF", 4);
  auto t = static_cast<std::uint16_t>(type);
  std::memcpy(p + 4, &version, 2);
  std::memcpy(p + 6, &t, 2);
  std::memcpy(p + 8, &step, 4);
  std::memcpy(p + 12, &length, 4);
}

/// oacfw/remote/shm.py's region: counters, then one message slot per direction
constexpr std::size_t kShmHead = 128;

class Connection {
 public:
  Connection(int fd, bool stream, double spin_us = 0.0)
      : fd_(fd), stream_(stream), spin_(std::chrono::nanoseconds(
                                       static_cast<std::int64_t>(spin_us * 1e3))) {}
  ~Connection() {
    if (shm_) ::munmap(shm_, kShmHead + 2 * capacity_);
    ::close(fd_);
  }

  /// Map the region HELLO offers (the client's end: it reads the first slot, writes the
  /// second); messages go through it after use_shm().  Throws what went wrong.
  void map_shm(const std::string& path, std::size_t capacity) {
    int fd = ::open(path.c_str(), O_RDWR);
    if (fd < 0) throw std::runtime_error(path + ": " + std::strerror(errno));
    struct stat st;
    std::size_t size = kShmHead + 2 * capacity;
    if (::fstat(fd, &st) != 0 || static_cast<std::size_t>(st.st_size) != size) {
      ::close(fd);
      throw std::runtime_error(path + " is not a region of capacity " + std::to_string(capacity));
    }
    void* p = ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    ::close(fd);
    if (p == MAP_FAILED) throw std::runtime_error(std::string("mmap: ") + std::strerror(errno));
    shm_ = static_cast<char*>(p);
    capacity_ = capacity;
    auto* ctr = reinterpret_cast<std::uint64_t*>(shm_);
    in_seq_ = ctr, in_len_ = ctr + 1, out_seq_ = ctr + 8, out_len_ = ctr + 9;
    in_ = shm_ + kShmHead, out_ = shm_ + kShmHead + capacity;
    seen_ = __atomic_load_n(in_seq_, __ATOMIC_ACQUIRE);
    sent_ = __atomic_load_n(out_seq_, __ATOMIC_ACQUIRE);
  }
  void use_shm() { on_shm_ = shm_ != nullptr; }

  /// the next message into buf_ (header + body); its length, 0 when the peer closed.  On a
  /// Unix socket with a spin, busy-polls that long for it first, then blocks.  Over shared
  /// memory it spins until the message is there, checking every 100 us whether the silent
  /// socket hung up (after 20 ms, sleeping 100 us between the checks).
  std::size_t recv() {
    if (on_shm_) {
      auto start = std::chrono::steady_clock::now(), check = start;
      auto idle = start + std::chrono::milliseconds(20);  // shm.py's IDLE_NS
      while (__atomic_load_n(in_seq_, __ATOMIC_ACQUIRE) == seen_) {
        auto now = std::chrono::steady_clock::now();
        if (now >= check) {
          struct pollfd pf{fd_, POLLIN, 0};
          if (::poll(&pf, 1, 0) > 0) return 0;  // nothing travels on it now: a hang-up
          if (now < idle)
            check = now + std::chrono::microseconds(100);
          else  // a quiet session: stop holding a core
            std::this_thread::sleep_for(std::chrono::microseconds(100));
        }
      }
      seen_ = __atomic_load_n(in_seq_, __ATOMIC_ACQUIRE);
      std::size_t n = std::min<std::size_t>(__atomic_load_n(in_len_, __ATOMIC_RELAXED), capacity_);
      buf_.resize(std::max<std::size_t>(n, kHeaderSize));
      std::memcpy(buf_.data(), in_, n);
      return n;
    }
    if (!stream_) {
      if (buf_.size() < (1u << 16)) buf_.resize(1u << 16);
      if (spin_.count() > 0) {  // until a message (or a hang-up) is there, or the spin ends
        auto deadline = std::chrono::steady_clock::now() + spin_;
        while (::recv(fd_, buf_.data(), 1, MSG_PEEK | MSG_DONTWAIT) < 0 &&
               (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) &&
               std::chrono::steady_clock::now() < deadline) {
        }
      }
      for (;;) {
        ssize_t n = ::recv(fd_, buf_.data(), buf_.size(), MSG_PEEK | MSG_TRUNC);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return 0;
        if (static_cast<std::size_t>(n) > buf_.size()) buf_.resize(n);
        n = ::recv(fd_, buf_.data(), buf_.size(), 0);
        return n <= 0 ? 0 : static_cast<std::size_t>(n);
      }
    }
    if (buf_.size() < kHeaderSize) buf_.resize(kHeaderSize);
    if (!read(0, kHeaderSize)) return 0;
    std::uint32_t length;
    std::memcpy(&length, buf_.data() + 12, 4);
    if (length > kMaxBody) throw std::runtime_error("message body longer than 16 MiB");
    buf_.resize(kHeaderSize + length);
    return read(kHeaderSize, kHeaderSize + length) ? kHeaderSize + length : 0;
  }

  void send(const char* data, std::size_t n) {
    if (on_shm_) {  // the message, its length, then (releasing both) the sequence number
      if (n > capacity_) throw std::runtime_error("a message longer than the shared memory");
      std::memcpy(out_, data, n);
      __atomic_store_n(out_len_, static_cast<std::uint64_t>(n), __ATOMIC_RELAXED);
      __atomic_store_n(out_seq_, ++sent_, __ATOMIC_RELEASE);
      return;
    }
    std::size_t done = 0;
    while (done < n) {
      ssize_t k = ::send(fd_, data + done, n - done, MSG_NOSIGNAL);
      if (k < 0 && errno == EINTR) continue;
      if (k <= 0) throw std::runtime_error(std::string("send: ") + std::strerror(errno));
      done += static_cast<std::size_t>(k);
    }
  }

  void send(MsgType type, std::uint32_t step, const std::string& body) {
    std::vector<char> m(kHeaderSize + body.size());
    put_header(m.data(), type, step, static_cast<std::uint32_t>(body.size()));
    std::copy(body.begin(), body.end(), m.begin() + kHeaderSize);
    send(m.data(), m.size());
  }

  std::vector<char> buf_;
  std::vector<double> doubles_;

 private:
  bool read(std::size_t from, std::size_t to) {
    while (from < to) {
      ssize_t n = ::recv(fd_, buf_.data() + from, to - from, 0);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return false;
      from += static_cast<std::size_t>(n);
    }
    return true;
  }
  int fd_;
  bool stream_;
  std::chrono::nanoseconds spin_;
  char* shm_ = nullptr;
  char *in_ = nullptr, *out_ = nullptr;
  std::uint64_t *in_seq_ = nullptr, *in_len_ = nullptr, *out_seq_ = nullptr, *out_len_ = nullptr;
  std::uint64_t seen_ = 0, sent_ = 0;
  std::size_t capacity_ = 0;
  bool on_shm_ = false;
};

struct Reply : std::runtime_error {  // answered with ERROR; the session ends
  using std::runtime_error::runtime_error;
};

/// the command's float64 body: qd (7), status, iterations, n_rows, n_rows_active,
/// bounds_active (7), then K x {link}, {position 3}, ... column by column (wire.py)
inline void pack(const Command& c, std::vector<double>& b) {
  const std::size_t k = c.points.size();
  b.assign(18 + 11 * k, 0.0);
  double* p = b.data();
  for (int j = 0; j < 7; ++j) p[j] = c.qd[j];
  p[7] = static_cast<int>(c.status);
  p[8] = c.iterations;
  p[9] = c.n_rows;
  p[10] = c.n_rows_active;
  for (int j = 0; j < 7; ++j) p[11 + j] = c.bounds_active[j] ? 1.0 : 0.0;
  double* link = p + 18;
  double* pos = link + k;
  double* dir = pos + 3 * k;
  double* mag = dir + 3 * k;
  double* dist = mag + k;
  double* obs = dist + k;
  double* act = obs + k;
  for (std::size_t i = 0; i < k; ++i) {
    const ControlPoint& cp = c.points[i];
    link[i] = cp.link;
    for (int a = 0; a < 3; ++a) {
      pos[3 * i + a] = cp.position[a];
      dir[3 * i + a] = cp.direction[a];
    }
    mag[i] = cp.magnitude;
    dist[i] = cp.distance;
    obs[i] = cp.obstacle;
    act[i] = cp.active ? 1.0 : 0.0;
  }
}

inline std::size_t step_doubles(int n, bool kin) {
  return 37 + 8 * static_cast<std::size_t>(n) + (kin ? 68 + 29 * static_cast<std::size_t>(n) : 0);
}

inline StepInput unpack_step(const double* p, int n, bool kin, std::uint32_t step) {
  StepInput s;
  s.step = step;
  s.t = p[0];
  s.dt = p[1];
  s.q = p + 2;
  s.qd = p + 9;
  s.ref_position = p + 16;
  s.ref_rotation = p + 19;
  s.ref_linear_velocity = p + 28;
  s.ref_angular_velocity = p + 31;
  s.task_dim = static_cast<int>(p[34]);
  s.position_gain = p[35];
  s.orientation_gain = p[36];
  s.n_obstacles = n;
  const double* o = p + 37;
  s.obs_position = o;
  s.obs_velocity = o + 3 * n;
  s.obs_radius = o + 6 * n;
  s.obs_visible = o + 7 * n;
  if (kin) {
    const double* k = o + 8 * n;
    s.ee_position = k;
    s.ee_rotation = k + 3;
    s.ee_jacobian = k + 12;
    s.qd_lower = k + 54;
    s.qd_upper = k + 61;
    s.closest_distance = k + 68;
    s.closest_point = k + 68 + n;
    s.closest_normal = k + 68 + 4 * n;
    s.closest_link = k + 68 + 7 * n;
    s.closest_jacobian = k + 68 + 8 * n;
  }
  return s;
}

inline std::string escape(const std::string& s) { return nlohmann::json(s).dump(); }

inline void session(Connection& c, const Factory& factory) {
  std::unique_ptr<Controller> ctrl;
  int n = -1, k = 0;
  std::vector<double> out;
  std::vector<char> msg;
  for (;;) {
    std::size_t len = c.recv();
    if (len == 0) return;  // oacfw closed the connection
    const char* b = c.buf_.data();
    if (len < kHeaderSize || std::memcmp(b, "OACF", 4) != 0)
      throw Reply("a message without the OACF header");
    std::uint16_t version, type;
    std::uint32_t step, length;
    std::memcpy(&version, b + 4, 2);
    std::memcpy(&type, b + 6, 2);
    std::memcpy(&step, b + 8, 4);
    std::memcpy(&length, b + 12, 4);
    if (version != kProtocolVersion)
      throw Reply("this client speaks protocol version " + std::to_string(kProtocolVersion) +
                  "; oacfw sent version " + std::to_string(version));
    if (length != len - kHeaderSize) throw Reply("a message whose header says another length");
    std::vector<double>& num = c.doubles_;  // the body as float64 (copied: no aliasing)
    num.resize(length / 8);
    std::memcpy(num.data(), b + kHeaderSize, 8 * num.size());
    const double* body = num.data();
    switch (static_cast<MsgType>(type)) {
      case MsgType::Hello: {
        auto hello = nlohmann::json::parse(b + kHeaderSize, b + len);
        try {
          ctrl = factory(hello.value("params", nlohmann::json::object()),
                         hello.at("dt").get<double>());
        } catch (const std::exception& e) {
          throw Reply(std::string("the controller could not start: ") + e.what());
        }
        nlohmann::json features = nlohmann::json::array();
        if (ctrl->wants_kinematics()) features.push_back("kinematics");
        bool shm = hello.contains("shm");
        if (shm) {  // oacfw offers shared memory: map it, say so, then use it
          try {
            c.map_shm(hello["shm"].at("path").get<std::string>(),
                      hello["shm"].at("capacity").get<std::size_t>());
          } catch (const std::exception& e) {
            throw Reply(std::string("the shared memory HELLO offers cannot be mapped: ") + e.what());
          }
          features.push_back("shared_memory");
        }
        c.send(MsgType::Welcome, 0, "{\"name\": " + escape(ctrl->name()) + ", \"version\": " +
                                        escape(ctrl->version()) + ", \"features\": " +
                                        features.dump() + "}");
        if (shm) c.use_shm();
        break;
      }
      case MsgType::Reset: {
        if (!ctrl) throw Reply("RESET before HELLO");
        n = static_cast<int>(body[0]);
        if (length != 8 * (16 + 8 * static_cast<std::size_t>(n))) throw Reply("RESET of a wrong length");
        ResetInput r{body[1], body + 2, body + 9, n, body + 16, body + 16 + 3 * n,
                     body + 16 + 6 * n, body + 16 + 7 * n};
        try {
          k = ctrl->reset(r);
        } catch (const std::exception& e) {
          throw Reply(std::string("reset failed: ") + e.what());
        }
        double kk = k;
        msg.assign(kHeaderSize + 8, 0);
        put_header(msg.data(), MsgType::Ready, 0, 8);
        std::memcpy(msg.data() + kHeaderSize, &kk, 8);
        c.send(msg.data(), msg.size());
        break;
      }
      case MsgType::Step: {
        if (n < 0) throw Reply("STEP before RESET");
        bool kin = ctrl->wants_kinematics();
        if (length != 8 * step_doubles(n, kin))
          throw Reply("STEP " + std::to_string(step) + " of " + std::to_string(length) +
                      " body bytes, expected " + std::to_string(8 * step_doubles(n, kin)));
        Command cmd;
        cmd.points.resize(k);
        try {
          ctrl->step(unpack_step(body, n, kin, step), cmd);
        } catch (const std::exception& e) {
          throw Reply("step " + std::to_string(step) + " failed: " + e.what());
        }
        if (cmd.points.size() != static_cast<std::size_t>(k))
          throw Reply("step " + std::to_string(step) + " returned " +
                      std::to_string(cmd.points.size()) + " control points, reset() said " +
                      std::to_string(k));
        pack(cmd, out);
        msg.resize(kHeaderSize + 8 * out.size());
        put_header(msg.data(), MsgType::Command, step, static_cast<std::uint32_t>(8 * out.size()));
        std::memcpy(msg.data() + kHeaderSize, out.data(), 8 * out.size());
        c.send(msg.data(), msg.size());
        break;
      }
      case MsgType::Bye:
        c.send(MsgType::Bye, 0, "");
        return;
      default:
        throw Reply("unexpected message type " + std::to_string(type));
    }
  }
}

inline void run_session(int fd, bool stream, Factory factory, double spin_us) {
  Connection c(fd, stream, spin_us);
  try {
    session(c, factory);
  } catch (const std::exception& e) {  // Reply, a JSON error, a send failure
    try {
      c.send(MsgType::Error, 0, e.what());
    } catch (...) {
    }
  }
}

}  // namespace detail

/// The endpoint to listen on: argv[1], else $OACFW_REMOTE_ENDPOINT (set by oacfw when it
/// starts the controller itself).
inline std::string endpoint_from(int argc, char** argv) {
  if (argc > 1) return argv[1];
  const char* env = std::getenv("OACFW_REMOTE_ENDPOINT");
  return env ? env : "";
}

/// Listen at `endpoint` and serve one controller per connection (each in its own thread)
/// until killed, or after `max_sessions` (> 0) sessions.  After each reply a session
/// busy-polls `spin_us` [us] for the next message before it blocks (Unix sockets; 0:
/// block at once), as `python -m oacfw.remote serve --spin-us` does; negative: the value
/// of $OACFW_REMOTE_SPIN_US, else 0.  Returns 2 (with a message on stderr) when the
/// endpoint is malformed or taken, or the spin is not a number from 0 to 1000000.
inline int serve(const std::string& endpoint, Factory factory, int max_sessions = -1,
                 double spin_us = -1.0) {
  detail::Endpoint ep;
  try {
    ep = detail::parse(endpoint);
  } catch (const std::exception& e) {
    std::cerr << "oacfw remote: " << e.what() << "\n";
    return 2;
  }
  if (spin_us < 0.0) {
    const char* env = std::getenv("OACFW_REMOTE_SPIN_US");
    spin_us = 0.0;
    if (env && *env) {
      char* end = nullptr;
      spin_us = std::strtod(env, &end);
      if (*end != '\0' || !(spin_us >= 0.0 && spin_us <= 1e6)) {
        std::cerr << "oacfw remote: OACFW_REMOTE_SPIN_US=" << env
                  << ": expected 0 to 1000000 [us]\n";
        return 2;
      }
    }
  } else if (!(spin_us <= 1e6)) {
    std::cerr << "oacfw remote: spin_us=" << spin_us << ": expected 0 to 1000000 [us]\n";
    return 2;
  }
  int fd;
  if (ep.tcp) {
    fd = ::socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(ep.port));
    ::inet_pton(AF_INET, ep.host.c_str(), &a.sin_addr);
    if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      std::cerr << "oacfw remote: endpoint " << endpoint << " is taken: " << std::strerror(errno) << "\n";
      return 2;
    }
  } else {
    fd = ::socket(AF_UNIX, SOCK_SEQPACKET, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, ep.path.c_str(), sizeof a.sun_path - 1);
    if (::access(ep.path.c_str(), F_OK) == 0) {  // a socket file: in use, or left by a dead server
      int probe = ::socket(AF_UNIX, SOCK_SEQPACKET, 0);
      bool used = ::connect(probe, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
      ::close(probe);
      if (used) {
        std::cerr << "oacfw remote: endpoint " << endpoint << " is taken: another process listens there\n";
        return 2;
      }
      ::unlink(ep.path.c_str());
    }
    if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      std::cerr << "oacfw remote: cannot bind " << endpoint << ": " << std::strerror(errno) << "\n";
      return 2;
    }
  }
  ::listen(fd, 16);
  std::cerr << "oacfw remote: listening at " << endpoint << std::endl;
  std::vector<std::thread> sessions;
  while (max_sessions <= 0 || static_cast<int>(sessions.size()) < max_sessions) {
    int c = ::accept(fd, nullptr, nullptr);
    if (c < 0) {
      if (errno == EINTR) continue;
      break;
    }
    if (ep.tcp) {
      int one = 1;
      ::setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    }
    sessions.emplace_back(detail::run_session, c, ep.tcp, factory, spin_us);
  }
  for (auto& t : sessions) t.join();
  ::close(fd);
  if (!ep.tcp) ::unlink(ep.path.c_str());
  return 0;
}

}  // namespace oacfw::remote
