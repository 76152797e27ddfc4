// holdsite-sim: the simulated cell as a process over LCM, the time master in lockstep with the
// controller (cell_server.hpp).
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <thread>

#include "holdsite/cell_server.hpp"
#include "holdsite/daemon.hpp"
#include "holdsite/error.hpp"

namespace {

constexpr const char* kName = "holdsite-sim";
constexpr int kExitFinished = 0, kExitRuntime = 1, kExitUsage = 2, kExitStopped = 3;

const char* kHelp = R"(usage: holdsite-sim [--lcm-url URL] [--seed N] [--parts TYPE:COUNT[,...]] [--realtime] [--quiet]
       holdsite-sim --help | --version

The simulated bin-picking cell (ODE) over LCM: loads both bins with the same parts (seeded),
then serves the robot, the hand and the cameras to the controller, advancing its clock only
within the controller's GRANTs (lockstep: the result does not depend on process scheduling).

options:
  --lcm-url URL   LCM provider (default udpm://239.255.76.67:7667?ttl=0). On a host with only
                  loopback, multicast needs `ip link set lo up && ip route add 224.0.0.0/4 dev lo`.
  --seed N        seed of the part drops and the sensor noise (default 0)
  --parts SPEC    parts per bin, e.g. connecting_rod:20 or connecting_rod:10,yoke:5
                  (types: connecting_rod, yoke, cylinder; default connecting_rod:20)
  --realtime      pace the simulated clock to the wall clock (for watching); default: as fast as it goes
  --quiet         log only errors and the final line

messages: subscribes HOLDSITE_ARM_COMMAND, HOLDSITE_CAMERA_REQUEST, HOLDSITE_CLOCK (GRANT),
HOLDSITE_STATS; publishes HOLDSITE_CAMERA_A/B, HOLDSITE_ARM_STATUS, HOLDSITE_TRUTH,
HOLDSITE_CLOCK (TICK), HOLDSITE_HEARTBEAT.

exit codes:
  0  the controller reported the session finished
  1  runtime error (transport failure)
  2  usage error (the message names the option)
  3  stopped by SIGINT or SIGTERM before the session finished (a clean exit)
)";

}  // namespace

int main(int argc, char** argv) {
  using namespace holdsite;
  std::string url = kUdpLoopbackUrl, parts_spec = "connecting_rod:20";
  std::uint64_t seed = 0;
  bool realtime = false, quiet = false;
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
      std::cout << "holdsite-sim " << HOLDSITE_VERSION << "\n";
      return 0;
    } else if (a == "--lcm-url") {
      url = value("--lcm-url");
    } else if (a == "--seed") {
      const std::string v = value("--seed");
      char* end = nullptr;
      const long long s = std::strtoll(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || s < 0) {
        daemon::log(kName, "error: --seed '%s' must be a non-negative integer", v.c_str());
        return kExitUsage;
      }
      seed = static_cast<std::uint64_t>(s);
    } else if (a == "--parts") {
      parts_spec = value("--parts");
    } else if (a == "--realtime") {
      realtime = true;
    } else if (a == "--quiet") {
      quiet = true;
    } else {
      daemon::log(kName, "error: unknown option '%s' (see --help)", a.c_str());
      return kExitUsage;
    }
  }
  std::vector<sim::PartCount> parts;
  try {
    std::size_t start = 0;
    while (start <= parts_spec.size()) {
      const std::size_t comma = std::min(parts_spec.find(',', start), parts_spec.size());
      const std::string item = parts_spec.substr(start, comma - start);
      const std::size_t colon = item.find(':');
      if (colon == std::string::npos) throw ConfigError("--parts '" + parts_spec + "': expected TYPE:COUNT[,TYPE:COUNT...]");
      char* end = nullptr;
      const std::string n = item.substr(colon + 1);
      const long count = std::strtol(n.c_str(), &end, 10);
      if (n.empty() || *end != '\0' || count < 0) throw ConfigError("--parts '" + parts_spec + "': count '" + n + "' is not a non-negative integer");
      parts.push_back({sim::part_type_from_string(item.substr(0, colon)), static_cast<int>(count)});
      start = comma + 1;
    }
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
  sim::CellConfig cc;
  cc.seed = seed;
  sim::Cell cell(cc);
  for (int b = 0; b < 2; ++b) {
    auto r = cell.load(b, parts);
    if (!quiet) daemon::log(kName, "bin %c: %d parts dropped, settled %s after %.2f s", "AB"[b], r.dropped, r.settled ? "yes" : "NO", r.settle_time);
  }
  CellServer server(cell, *transport);
  daemon::Heartbeat hb(*transport, kName);
  if (!quiet) daemon::log(kName, "serving the cell on %s", url.c_str());
  server.start();
  int rc = kExitStopped;
  const auto wall0 = std::chrono::steady_clock::now();
  const std::int64_t sim0 = server.utime();
  auto last_progress = std::chrono::steady_clock::now();
  std::int64_t grants = server.grants();
  try {
    while (!daemon::stop_signal().load()) {
      transport->handle(50);
      hb.maybe_send(server.utime(), heartbeat_t::RUNNING);
      if (server.done()) {
        rc = kExitFinished;
        break;
      }
      const auto now = std::chrono::steady_clock::now();
      if (server.grants() != grants) {
        grants = server.grants();
        last_progress = now;
        if (realtime) {
          const auto ahead = std::chrono::microseconds(server.utime() - sim0) - (now - wall0);
          if (ahead > std::chrono::microseconds(0)) std::this_thread::sleep_for(ahead);
        }
      } else if (now - last_progress > std::chrono::milliseconds(200)) {
        server.repeat_tick();  // a lost TICK, or a controller that is not up yet
        last_progress = now;
      }
    }
  } catch (const TransportError& e) {
    daemon::log(kName, "error: %s", e.what());
    rc = kExitRuntime;
  }
  if (rc == kExitStopped) daemon::log(kName, "stopped by signal %d", daemon::stop_signal().load());
  hb.maybe_send(server.utime(), rc == kExitFinished ? heartbeat_t::FINISHED : rc == kExitStopped ? heartbeat_t::STOPPING : heartbeat_t::FAILED, "", true);
  const auto c = cell.census();
  daemon::log(kName, "simulated %.1f s in %lld steps; parts: bin A %d, bin B %d, hand %d, sites %d, out %d", server.utime() * 1e-6,
              static_cast<long long>(server.steps()), c[0], c[1], c[2], c[3] + c[4], c[5]);
  return rc;
}
