#include "holdsite/transport/daemon.hpp"

namespace holdsite::daemon {

std::atomic<int>& stop_signal() {
  static std::atomic<int> s{0};
  return s;
}

namespace {
void on_signal(int sig) { stop_signal().store(sig); }
}  // namespace

void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

std::unique_ptr<Transport> start(const char* process, const std::string& url) {
  std::unique_ptr<Transport> transport;
  try {
    transport = make_lcm_transport(url);
  } catch (const TransportError& e) {
    log(process, "error: %s", e.what());
    std::exit(kExitRuntime);
  }
  install_signal_handlers();
  return transport;
}

void final_heartbeat(Heartbeat& hb, const char* process, int rc, std::int64_t sim_utime, const std::string& message) {
  if (rc == kExitStopped) log(process, "stopped by signal %d", stop_signal().load());
  hb.maybe_send(sim_utime, rc == kExitFinished ? heartbeat_t::FINISHED : rc == kExitStopped ? heartbeat_t::STOPPING : heartbeat_t::FAILED,
                message, true);
}

}  // namespace holdsite::daemon
