// holdsited: the controller as a daemon over LCM (executive, vision task, dual-bin cycle).
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>

#include "holdsite/cycle.hpp"
#include "holdsite/daemon.hpp"
#include "holdsite/error.hpp"
#include "holdsite/transport.hpp"

namespace {

constexpr const char* kName = "holdsited";
constexpr int kExitFinished = 0, kExitRuntime = 1, kExitUsage = 2, kExitStopped = 3;

const char* kHelp = R"(usage: holdsited [--lcm-url URL] [--config CELL.toml] [--trace FILE.csv] [--quiet]
       holdsited --print-config | --help | --version

The holdsite controller over LCM: calibrates both cameras, runs the dual-bin cycle (arm task
with priority, vision task in slices while the arm waits) against the cell on the bus, in
lockstep with the cell's clock, until both bins are empty.

options:
  --lcm-url URL      LCM provider (default udpm://239.255.76.67:7667?ttl=0; memq:// is only
                     useful inside one process). On a host with only loopback, multicast needs
                     `ip link set lo up && ip route add 224.0.0.0/4 dev lo` (as root).
  --config FILE      controller configuration, TOML (see --print-config for every key and its
                     default; unknown keys are errors)
  --trace FILE       write the executive's event trace as CSV (utime_us,task,event,bin,value)
  --quiet            log only errors and the final line
  --print-config     print every configuration key with its default, and exit
  --help, --version

messages: subscribes HOLDSITE_CLOCK (TICK), HOLDSITE_ARM_STATUS, HOLDSITE_CAMERA_A/B; publishes
HOLDSITE_ARM_COMMAND, HOLDSITE_CAMERA_REQUEST, HOLDSITE_VISION_A/B, HOLDSITE_GRASP,
HOLDSITE_STATS, HOLDSITE_CLOCK (GRANT), HOLDSITE_HEARTBEAT (once a second). Logs to stderr.

exit codes:
  0  the session finished (both bins empty)
  1  runtime error (transport failure, the session stopped early; the log says why)
  2  usage or configuration error (the message names the option or key)
  3  stopped by SIGINT or SIGTERM before the session finished (a clean exit)
)";

}  // namespace

int main(int argc, char** argv) {
  using namespace holdsite;
  std::string url = kUdpLoopbackUrl, config_path, trace_path;
  bool quiet = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* opt) -> std::string {
      if (i + 1 >= argc) {
        daemon::log(kName, "error: %s needs a value (see --help)", opt);
        std::exit(kExitUsage);
      }
      return argv[++i];
    };
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      return 0;
    } else if (a == "--version") {
      std::cout << "holdsited " << HOLDSITE_VERSION << "\n";
      return 0;
    } else if (a == "--print-config") {
      std::cout << describe_controller_config();
      return 0;
    } else if (a == "--lcm-url") {
      url = value("--lcm-url");
    } else if (a == "--config") {
      config_path = value("--config");
    } else if (a == "--trace") {
      trace_path = value("--trace");
    } else if (a == "--quiet") {
      quiet = true;
    } else {
      daemon::log(kName, "error: unknown option '%s' (see --help)", a.c_str());
      return kExitUsage;
    }
  }
  ControllerConfig config;
  try {
    std::string text;
    if (!config_path.empty()) {
      std::ifstream f(config_path);
      if (!f) {
        daemon::log(kName, "error: --config %s: cannot open the file", config_path.c_str());
        return kExitUsage;
      }
      std::stringstream ss;
      ss << f.rdbuf();
      text = ss.str();
    }
    config = parse_controller_config(text, config_path.empty() ? "defaults" : config_path);
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitUsage;
  }
  std::unique_ptr<Transport> transport;
  try {
    transport = make_lcm_transport(url);
  } catch (const TransportError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitRuntime;
  }
  daemon::install_signal_handlers();
  Controller controller(config, *transport);
  daemon::Heartbeat hb(*transport, kName);
  if (!quiet) daemon::log(kName, "listening on %s", url.c_str());
  hb.maybe_send(0, heartbeat_t::STARTING, "", true);
  int rc = kExitStopped;
  try {
    while (!daemon::stop_signal().load()) {
      transport->handle(100);
      hb.maybe_send(controller.now(), heartbeat_t::RUNNING);
      if (!controller.error().empty()) {
        daemon::log(kName, "error: %s", controller.error().c_str());
        rc = kExitRuntime;
        break;
      }
      if (controller.finished()) {
        const auto& s = controller.stats();
        rc = s.failure.empty() ? kExitFinished : kExitRuntime;
        if (!s.failure.empty()) daemon::log(kName, "error: the session stopped: %s", s.failure.c_str());
        break;
      }
    }
  } catch (const TransportError& e) {
    daemon::log(kName, "error: %s", e.what());
    rc = kExitRuntime;
  }
  const auto& s = controller.stats();
  if (rc == kExitStopped) daemon::log(kName, "stopped by signal %d", daemon::stop_signal().load());
  hb.maybe_send(controller.now(), rc == kExitFinished ? heartbeat_t::FINISHED : rc == kExitStopped ? heartbeat_t::STOPPING : heartbeat_t::FAILED,
                s.failure, true);
  daemon::log(kName, "%d parts removed in %d image cycles, %d attempts, %d overruns, simulated time %.1f s",
              s.parts_removed, s.image_cycles, s.attempts, s.overruns, controller.now() * 1e-6);
  if (!trace_path.empty()) {
    std::ofstream f(trace_path);
    f << "utime_us,task,event,bin,value\n";
    for (const auto& e : controller.trace().events())
      f << e.utime << ',' << to_string(e.task) << ',' << to_string(e.kind) << ',' << int(e.bin) << ',' << e.value << '\n';
  }
  return rc;
}
