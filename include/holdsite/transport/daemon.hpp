// Shared by the two daemons (holdsited, holdsite-sim): their exit codes, the start-up (transport,
// signals), SIGINT/SIGTERM turned into a flag the main loop polls, heartbeats, stderr logging with
// the process name, and the command line.
#pragma once

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>

#include <holdsite/heartbeat_t.hpp>

#include "holdsite/transport/transport.hpp"

namespace holdsite::daemon {

// Exit codes of both daemons (their --help lists them).
enum Exit : int {
  kExitFinished = 0,  // the session finished
  kExitRuntime = 1,   // runtime error (transport failure, the session stopped early)
  kExitUsage = 2,     // usage or configuration error
  kExitStopped = 3,   // stopped by SIGINT or SIGTERM
};

// The signal that asked the process to stop (0: none yet).
std::atomic<int>& stop_signal();
void install_signal_handlers();

template <typename... A>
void log(const char* process, const char* fmt, A... a) {
  std::fprintf(stderr, "%s: ", process);
  std::fprintf(stderr, fmt, a...);
  std::fputc('\n', stderr);
}

// A supervisor (holdsite run --processes) that starts a daemon with HOLDSITE_PARENT_PID=<its own
// pid> in the environment makes the daemon's life end with its own: when the supervisor dies,
// however (SIGKILL, a crash, a test's timeout), the kernel sends the daemon SIGTERM
// (PR_SET_PDEATHSIG), and a daemon whose supervisor is gone already at start-up exits at once.
// Without it a daemon outlives whoever started it, as a daemon run by hand should.
inline constexpr const char* kParentPidEnv = "HOLDSITE_PARENT_PID";
void die_with_parent(const char* process);

// The start-up both daemons share: die_with_parent(), the transport for `url`, then the
// SIGINT/SIGTERM handlers. A transport that cannot be created is logged (the message names the
// URL and, for udpm on a loopback-only host, the route to add) and ends the process with
// kExitRuntime.
std::unique_ptr<Transport> start(const char* process, const std::string& url);

inline std::int64_t wall_utime() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

class Heartbeat {
 public:
  Heartbeat(Transport& t, std::string process) : t_(t), process_(std::move(process)) {}
  // Sends one if `period_us` of wall time has passed since the last (or `force`).
  void maybe_send(std::int64_t sim_utime, std::int8_t state, const std::string& message = "", bool force = false,
                  std::int64_t period_us = 1'000'000) {
    const std::int64_t now = wall_utime();
    if (!force && now - last_ < period_us) return;
    last_ = now;
    holdsite::heartbeat_t h{};
    h.utime = sim_utime;
    h.wall_utime = now;
    h.process = process_;
    h.pid = static_cast<std::int32_t>(getpid());
    h.sequence = ++seq_;
    h.state = state;
    h.message = message;
    t_.publish(channel::kHeartbeat, h);
  }

 private:
  Transport& t_;
  std::string process_;
  std::int64_t last_ = 0, seq_ = 0;
};

// The last heartbeat, with the state `rc` means (FINISHED, STOPPING or FAILED); a stop by signal is
// logged first.
void final_heartbeat(Heartbeat& hb, const char* process, int rc, std::int64_t sim_utime, const std::string& message);

// The command line: `--flag` and `--option VALUE` in any order. A missing value or a bad number
// is logged and ends the process with `usage_exit`; --help/-h and --version print and return.
class ArgReader {
 public:
  ArgReader(int argc, char** argv, const char* process, int usage_exit)
      : argc_(argc), argv_(argv), process_(process), usage_exit_(usage_exit) {}

  bool next() {
    if (i_ + 1 >= argc_) return false;
    arg_ = argv_[++i_];
    return true;
  }
  const std::string& arg() const { return arg_; }

  // --help, -h or --version: printed; the caller exits 0.
  bool standard(const char* help, const char* version) const {
    if (arg_ == "--help" || arg_ == "-h") {
      std::cout << help;
      return true;
    }
    if (arg_ == "--version") {
      std::cout << process_ << " " << version << "\n";
      return true;
    }
    return false;
  }

  std::string value() {
    if (i_ + 1 >= argc_) {
      log(process_, "error: %s needs a value (see --help)", arg_.c_str());
      std::exit(usage_exit_);
    }
    return argv_[++i_];
  }

  // The value as an integer in [lo, hi]; `expected` completes "must be ..." in the error.
  long long integer(long long lo, long long hi, const char* expected) {
    const std::string v = value();
    char* end = nullptr;
    const long long n = std::strtoll(v.c_str(), &end, 10);
    if (v.empty() || *end != '\0' || n < lo || n > hi) {
      log(process_, "error: %s '%s' must be %s", arg_.c_str(), v.c_str(), expected);
      std::exit(usage_exit_);
    }
    return n;
  }

  // The value as a finite number in [lo, hi]; `expected` completes "must be ..." in the error.
  double real(double lo, double hi, const char* expected) {
    const std::string v = value();
    char* end = nullptr;
    const double x = std::strtod(v.c_str(), &end);
    if (v.empty() || *end != '\0' || !std::isfinite(x) || x < lo || x > hi) {
      log(process_, "error: %s '%s' must be %s", arg_.c_str(), v.c_str(), expected);
      std::exit(usage_exit_);
    }
    return x;
  }

  [[noreturn]] void unknown() const {
    log(process_, "error: unknown option '%s' (see --help)", arg_.c_str());
    std::exit(usage_exit_);
  }

 private:
  int argc_;
  char** argv_;
  const char* process_;
  int usage_exit_;
  int i_ = 0;
  std::string arg_;
};

}  // namespace holdsite::daemon
