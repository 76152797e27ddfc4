// Shared by the two daemons (holdsited, holdsite-sim): SIGINT/SIGTERM turned into a flag the
// main loop polls, heartbeats, and stderr logging with the process name.
#pragma once

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <string>

#include <holdsite/heartbeat_t.hpp>

#include "holdsite/transport.hpp"

namespace holdsite::daemon {

inline std::atomic<int>& stop_signal() {
  static std::atomic<int> s{0};
  return s;
}

inline void on_signal(int sig) { stop_signal().store(sig); }

inline void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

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

template <typename... A>
void log(const char* process, const char* fmt, A... a) {
  std::fprintf(stderr, "%s: ", process);
  std::fprintf(stderr, fmt, a...);
  std::fputc('\n', stderr);
}

}  // namespace holdsite::daemon
