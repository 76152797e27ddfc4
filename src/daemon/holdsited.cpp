// holdsited: the controller as a daemon over LCM (executive, vision task, dual-bin cycle).
#include <chrono>
#include <cerrno>
#include <csignal>
#include <filesystem>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>

#include "holdsite/control/controller.hpp"
#include "holdsite/transport/daemon.hpp"
#include "holdsite/error.hpp"
#include "holdsite/transport/transport.hpp"
#include "holdsite/units.hpp"

namespace {

constexpr const char* kName = "holdsited";
using namespace holdsite::daemon;  // the exit codes

const char* kHelp = R"(usage: holdsited [--lcm-url URL] [--config CELL.toml] [--trace FILE.csv] [--quiet]
                 [--checkpoint FILE] [--resume FILE] [--loads N] [--vision internal|external]
       holdsited --print-config | --help | --version

The holdsite controller over LCM: loads both cameras' models ([calibration] file, made by
holdsite calibrate) or calibrates them with the hand holding the target, runs the dual-bin
cycle (arm task with priority, vision task in slices while the arm waits) against the cell on
the bus, in lockstep with the cell's clock, until both bins are empty.

options:
  --lcm-url URL      LCM provider (default udpm://239.255.76.67:7667?ttl=0; memq:// is only
                     useful inside one process). On a host with only loopback, multicast needs
                     `ip link set lo up && ip route add 224.0.0.0/4 dev lo` (as root).
  --config FILE      controller configuration, TOML (see --print-config for every key and its
                     default; unknown keys are errors)
  --trace FILE       write the executive's event trace as CSV (utime_us,task,event,bin,value)
  --quiet            log only errors and the final line
  --checkpoint FILE  write the session's state (camera models, failure memories, the cycle's
                     position, statistics, protocol ids) to FILE after calibration and after
                     every attempt, atomically (FILE.tmp, then rename)
  --resume FILE      continue the session checkpointed in FILE against the cell on the bus (the
                     same, still running holdsite-sim): the arm is stopped, a held part carried to
                     its site, the hand sent HOME and both bins imaged again; then the cycle goes
                     on. Checkpoints go on being written to FILE (or to --checkpoint's)
  --loads N          work through N loads (default 1): when both bins are empty the cell is told
                     to RELOAD them (holdsite-sim --reload) and the session goes on (a soak)
  --vision SOURCE    where the holdsites come from ([vision] source): internal (the
                     [detector] method, here) or external (a node on the bus answers every
                     bin frame on HOLDSITE_EXT_VISION_A/B, e.g. `holdsite vision-node
                     MODULE:FUNCTION`; the cell's clock waits for it, within [vision]
                     external_budget_seconds; docs/external.md)
  --print-config     print every configuration key with its default, and exit
  --help, --version

messages: subscribes HOLDSITE_CLOCK (TICK), HOLDSITE_ARM_STATUS, HOLDSITE_CAMERA_A/B,
HOLDSITE_CAMERA_INFO, HOLDSITE_HEARTBEAT (and HOLDSITE_EXT_VISION_A/B with --vision external); publishes HOLDSITE_ARM_COMMAND, HOLDSITE_CAMERA_REQUEST, HOLDSITE_VISION_A/B,
HOLDSITE_GRASP, HOLDSITE_SKIP, HOLDSITE_STATS, HOLDSITE_CLOCK (GRANT), HOLDSITE_HEARTBEAT (once a second).
Logs to stderr; faults it survives (messages it could not decode, bad frames, a silent cell,
refused commands) as "warning:" lines, also with --quiet (docs/faults.md).

environment: HOLDSITE_PARENT_PID=PID (a supervisor's own pid, as holdsite run --processes sets it):
stop (SIGTERM) when that process dies, and at once if it is already gone.

exit codes:
  0  the session finished (both bins empty)
  1  runtime error (transport failure, the session stopped early; the log says why)
  2  usage or configuration error (the message names the option or key)
  3  stopped by SIGINT or SIGTERM before the session finished (a clean exit: the arm is sent a
     STOP and given up to 3 s to come to rest, the last statistics and the trace are written)
)";

}  // namespace

int main(int argc, char** argv) {
  using namespace holdsite;
  std::string url = kUdpLoopbackUrl, config_path, trace_path, checkpoint_path, resume_path, vision;
  bool quiet = false;
  int loads = 1;
  daemon::ArgReader args(argc, argv, kName, kExitUsage);
  while (args.next()) {
    const std::string& a = args.arg();
    if (args.standard(kHelp, HOLDSITE_VERSION)) {
      return 0;
    } else if (a == "--print-config") {
      std::cout << describe_controller_config();
      return 0;
    } else if (a == "--lcm-url") {
      url = args.value();
    } else if (a == "--config") {
      config_path = args.value();
    } else if (a == "--trace") {
      trace_path = args.value();
    } else if (a == "--quiet") {
      quiet = true;
    } else if (a == "--checkpoint") {
      checkpoint_path = args.value();
    } else if (a == "--resume") {
      resume_path = args.value();
    } else if (a == "--vision") {
      vision = args.value();
      if (vision != "internal" && vision != "external") {
        daemon::log(kName, "error: --vision must be internal or external, got '%s'", vision.c_str());
        return kExitUsage;
      }
    } else if (a == "--loads") {
      loads = static_cast<int>(args.integer(1, 100000, "an integer from 1 to 100000"));
    } else {
      args.unknown();
    }
  }
  ControllerConfig config;
  try {
    std::string text;
    if (!config_path.empty()) {
      std::error_code ec;
      if (std::filesystem::is_directory(config_path, ec)) {
        daemon::log(kName, "error: --config %s: is a directory; expected a configuration file (TOML text)", config_path.c_str());
        return kExitUsage;
      }
      std::ifstream f(config_path, std::ios::binary);
      if (!f) {
        daemon::log(kName, "error: --config %s: cannot open the file (%s)", config_path.c_str(), std::strerror(errno));
        return kExitUsage;
      }
      std::stringstream ss;
      ss << f.rdbuf();
      if (f.bad()) {
        daemon::log(kName, "error: --config %s: cannot read the file", config_path.c_str());
        return kExitUsage;
      }
      text = ss.str();
    }
    config = parse_controller_config(text, config_path.empty() ? "defaults" : config_path);
    if (!vision.empty()) config.external.enabled = vision == "external";  // the option wins over the file
    if (!config.calibration.file.empty()) Controller::read_calibration(config);  // a bad file is a configuration error
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitUsage;
  }
  std::unique_ptr<Transport> transport = daemon::start(kName, url);
  std::unique_ptr<Controller> made;
  try {
    // The executive's trace is kept only for --trace: otherwise its buffer would fill page by page
    // over a long session (a soak's RSS) for nothing.
    made = std::make_unique<Controller>(config, *transport, trace_path.empty() ? 0 : std::size_t{1} << 20);
  } catch (const ConfigError& e) {
    // A configuration the parser passed but a part of the controller refuses: still the file's fault.
    daemon::log(kName, "error: %s: %s", config_path.empty() ? "defaults" : config_path.c_str(), e.what());
    return kExitUsage;
  }
  Controller& controller = *made;
  controller.cycle().set_loads(loads);
  if (!resume_path.empty()) {
    try {
      controller.resume_from(resume_path);
    } catch (const ConfigError& e) {
      daemon::log(kName, "error: %s", e.what());
      return kExitUsage;
    }
    const auto& s = controller.stats();
    daemon::log(kName, "resuming from %s (restart %d): %d parts removed, %d attempts, load %d so far", resume_path.c_str(),
                controller.resumes(), s.parts_removed, s.attempts, controller.cycle().loads_done() + 1);
    if (checkpoint_path.empty()) checkpoint_path = resume_path;
  }
  if (!checkpoint_path.empty()) {
    try {
      controller.set_checkpoint(checkpoint_path);
    } catch (const ConfigError& e) {
      daemon::log(kName, "error: --checkpoint %s: %s", checkpoint_path.c_str(), e.what());
      return kExitUsage;
    }
  }
  // Fault notices are warnings, logged even with --quiet: they are what an operator must see.
  controller.set_logger([](const std::string& line) { daemon::log(kName, "warning: %s", line.c_str()); });
  daemon::Heartbeat hb(*transport, kName);
  if (!quiet) daemon::log(kName, "listening on %s", url.c_str());
  hb.maybe_send(0, heartbeat_t::STARTING, "", true);
  int rc = kExitStopped;
  int loads_logged = controller.cycle().loads_done();
  CycleStats at_load = controller.stats();
  try {
    while (!daemon::stop_signal().load()) {
      transport->handle(100);
      if (loads > 1 && controller.cycle().loads_done() != loads_logged) {
        // One line per load (a soak reads them): this load's share of the statistics.
        const auto& s = controller.stats();
        daemon::log(kName, "load %d done: %d parts removed in %d image cycles, %d attempts; session t = %.3f s", loads_logged + 1,
                    s.parts_removed - at_load.parts_removed, s.image_cycles - at_load.image_cycles, s.attempts - at_load.attempts,
                    utime_to_seconds(controller.now()));
        loads_logged = controller.cycle().loads_done();
        at_load = s;
      }
      controller.poll(config.cell_timeout);
      hb.maybe_send(controller.now(), heartbeat_t::RUNNING, controller.cell_lost() ? "waiting for the cell" : "");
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
    if (rc == kExitStopped) {
      // A signal mid-cycle: STOP the arm at the next TICK and give the cell time to bring it to
      // rest (a second signal, or a silent cell, cuts this short).
      const int sig = daemon::stop_signal().load();
      const std::string why = std::string("holdsited stopped by ") + (sig == SIGTERM ? "SIGTERM" : sig == SIGINT ? "SIGINT" : "signal " + std::to_string(sig));
      daemon::stop_signal().store(0);
      controller.request_stop(why);
      if (controller.cell_seen() && !controller.cell_lost() && !controller.finished()) {
        daemon::log(kName, "signal %d: stopping the arm", sig);
        const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(3);
        while (!controller.arm_stopped() && !daemon::stop_signal().load() && std::chrono::steady_clock::now() < until) transport->handle(50);
        if (controller.arm_stopped())
          daemon::log(kName, "the arm is stopped (STOP confirmed by the cell at t = %.3f s)", utime_to_seconds(controller.now()));
        else
          daemon::log(kName, "warning: the cell did not confirm the STOP within 3 s");
      }
      controller.publish_final_stats();
      daemon::stop_signal().store(sig);
    }
    if (controller.finished() && controller.error().empty() && controller.cell_seen()) {
      // The cell ends on our final statistics; on a lossy link it may not have them yet. Stay a
      // moment to answer its repeated TICKs with them (on_clock does), until it says it has ended.
      const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(2);
      while (!controller.cell_finished() && !daemon::stop_signal().load() && std::chrono::steady_clock::now() < until) transport->handle(50);
    }
  } catch (const TransportError& e) {
    daemon::log(kName, "error: %s", e.what());
    rc = kExitRuntime;
  } catch (const std::exception& e) {
    // Nothing may end the process as an abort: the final heartbeat and statistics still go out.
    daemon::log(kName, "error: %s", e.what());
    rc = kExitRuntime;
  }
  const auto& s = controller.stats();
  daemon::final_heartbeat(hb, kName, rc, controller.now(), s.failure);
  daemon::log(kName, "%d parts removed in %d image cycles, %d attempts, %d overruns, simulated time %.1f s",
              s.parts_removed, s.image_cycles, s.attempts, s.overruns, utime_to_seconds(controller.now()));
  if (!trace_path.empty()) {
    std::ofstream f(trace_path);
    f << "utime_us,task,event,bin,value\n";
    for (const auto& e : controller.trace().events())
      f << e.utime << ',' << to_string(e.task) << ',' << to_string(e.kind) << ',' << int(e.bin) << ',' << e.value << '\n';
  }
  return rc;
}
