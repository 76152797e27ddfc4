// holdsite-sim: the simulated cell as a process over LCM, the time master in lockstep with the
// controller (cell_server.hpp).
#include <chrono>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <thread>

#include "holdsite/sim/cell_server.hpp"
#include "holdsite/transport/daemon.hpp"
#include "holdsite/error.hpp"
#include "holdsite/robot_spec.hpp"
#include "holdsite/units.hpp"

namespace {

constexpr const char* kName = "holdsite-sim";
using namespace holdsite::daemon;  // the exit codes

const char* kHelp = R"(usage: holdsite-sim [--lcm-url URL] [--seed N] [--parts TYPE:COUNT[,...]] [--hand NAME] [--realtime] [--quiet]
                    [--journal FILE [--checkpoint FILE [--checkpoint-every N]] [--resume]]
                    [--mark BIN[:DX,DY,DEG]] [--frame-faults SPEC] [--camera KIND] [--field M] [--size N]
                    [--resend-ms MS] [--reload [--same-pile]]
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
  --hand NAME     the hand on the Z ram: pj (the 30 mm parallel jaw, default), pj-wide (95 mm
                  jaws), vacuum (a 30 mm bellows suction cup) or both (the pj jaws and the cup on
                  a tool changer, changed at a tool stand: TOOL_PJ, TOOL_VACUUM; not with
                  --checkpoint); published with every arm status ("both/pj" with the changer: the
                  tool mounted), and a controller whose [arm] hand differs refuses to drive it
  --realtime      pace the simulated clock to the wall clock (for watching); default: as fast as it goes
  --quiet         log only errors and the final line
  --journal FILE  append every input the cell acts on (commands, camera requests, GRANTs) to FILE
  --checkpoint FILE  with --journal: after every N-th GRANT (--checkpoint-every, default 1) write
                  the whole cell to FILE and empty the journal, which then holds only the inputs
                  since: a resume replays a bounded stretch instead of the whole session, into
                  the same world (docs/faults.md)
  --checkpoint-every N  GRANTs between checkpoints (an integer in 1..100000; default 1)
  --resume        with --journal: replay FILE first (same --seed and --parts), reaching the world
                  the killed process had, then carry on from its last TICK; with --checkpoint,
                  restore the checkpoint (if there is one yet) and replay the journal since it
  --mark BIN[:DX,DY,DEG]  paint a bright bar on bin A's or B's floor, DX, DY m from the floor's
                  centre, DEG from +x (default 0,0,30): a false holdsite the hand can never grasp
  --frame-faults SPEC  spoil bin frames, e.g. A3:blank,B2:saturated,A5:size,B4:missing (bin, its
                  image index, fault) to test the controller's handling of bad frames
  --camera KIND   intensity (8-bit gray, the default) or depth (a D415-class depth camera:
                  16-bit distance bin frames, infrared calibration frames; docs/sim.md); the
                  controller's [camera] kind must say the same, or it refuses the frames
  --field M       the side of each camera's square field, m (default 0.36: the floor, the
                  paper's camera; 0.495 with --size 176 sees the whole bin opening); the
                  controller's [camera] field
  --size N        each camera's image side, pixels (default 128); the controller's [session]
                  image_width and image_height must be N, or it refuses the frames
  --resend-ms MS  repeat the last TICK after MS of wall time without a GRANT (default 200)
  --reload        obey the controller's RELOAD command (holdsited --loads N): load both bins again
                  with --parts, for many loads through one session (bench/bench_soak.py)
  --same-pile     with --reload: every load drops the same piles as the first (each load the same
                  work, so a soak measures drift, not the piles' differences)

messages: subscribes HOLDSITE_ARM_COMMAND, HOLDSITE_CAMERA_REQUEST, HOLDSITE_CLOCK (GRANT),
HOLDSITE_STATS; publishes HOLDSITE_CAMERA_INFO and HOLDSITE_CAMERA_A/B, HOLDSITE_ARM_STATUS, HOLDSITE_TRUTH,
HOLDSITE_CLOCK (TICK), HOLDSITE_HEARTBEAT.

environment: HOLDSITE_PARENT_PID=PID (a supervisor's own pid, as holdsite run --processes sets it):
stop (SIGTERM) when that process dies, and at once if it is already gone.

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
  bool realtime = false, quiet = false, resume = false, reload = false, same_pile = false;
  std::string journal, checkpoint, mark, frame_faults, camera = "intensity", hand = "pj";
  int resend_ms = 200, checkpoint_every = 1, size = 0;
  double field = 0;
  daemon::ArgReader args(argc, argv, kName, kExitUsage);
  while (args.next()) {
    const std::string& a = args.arg();
    if (args.standard(kHelp, HOLDSITE_VERSION)) {
      return 0;
    } else if (a == "--lcm-url") {
      url = args.value();
    } else if (a == "--seed") {
      seed = static_cast<std::uint64_t>(args.integer(0, LLONG_MAX, "a non-negative integer"));
    } else if (a == "--parts") {
      parts_spec = args.value();
    } else if (a == "--hand") {
      hand = args.value();
    } else if (a == "--realtime") {
      realtime = true;
    } else if (a == "--quiet") {
      quiet = true;
    } else if (a == "--journal") {
      journal = args.value();
    } else if (a == "--checkpoint") {
      checkpoint = args.value();
    } else if (a == "--checkpoint-every") {
      checkpoint_every = static_cast<int>(args.integer(1, 100000, "an integer in 1..100000"));
    } else if (a == "--resume") {
      resume = true;
    } else if (a == "--reload") {
      reload = true;
    } else if (a == "--same-pile") {
      same_pile = true;
    } else if (a == "--mark") {
      mark = args.value();
    } else if (a == "--frame-faults") {
      frame_faults = args.value();
    } else if (a == "--camera") {
      camera = args.value();
    } else if (a == "--field") {
      field = args.real(0.1, 0.6, "a field side in metres from 0.1 to 0.6");
    } else if (a == "--size") {
      size = static_cast<int>(args.integer(16, 4096, "an image side in pixels from 16 to 4096"));
    } else if (a == "--resend-ms") {
      resend_ms = static_cast<int>(args.integer(1, 60000, "an integer in 1..60000"));
    } else {
      args.unknown();
    }
  }
  if (same_pile && !reload) {
    daemon::log(kName, "error: --same-pile: only with --reload (it says what a RELOAD drops)");
    return kExitUsage;
  }
  std::vector<sim::PartCount> parts;
  long long total = 0;
  try {
    std::size_t start = 0;
    while (start <= parts_spec.size()) {
      const std::size_t comma = std::min(parts_spec.find(',', start), parts_spec.size());
      const std::string item = parts_spec.substr(start, comma - start);
      const std::size_t colon = item.find(':');
      if (colon == std::string::npos) throw ConfigError("--parts '" + parts_spec + "': expected TYPE:COUNT[,TYPE:COUNT...]");
      char* end = nullptr;
      const std::string n = item.substr(colon + 1);
      errno = 0;
      const long long count = std::strtoll(n.c_str(), &end, 10);
      if (n.empty() || *end != '\0' || count < 0 || errno == ERANGE)
        throw ConfigError("--parts '" + parts_spec + "': count '" + n + "' is not a non-negative integer");
      const std::string type = item.substr(0, colon);
      try {
        parts.push_back({sim::part_type_from_string(type), 0});
      } catch (const ConfigError& e) {
        throw ConfigError("--parts '" + parts_spec + "': " + e.what());
      }
      total += count;
      if (count > robot_spec::kMaxPartsPerLoad || total > robot_spec::kMaxPartsPerLoad)
        throw ConfigError("--parts '" + parts_spec + "': " + std::to_string(count) + " " + type + ": out of range; expected at most " +
                          std::to_string(robot_spec::kMaxPartsPerLoad) + " parts per bin in all");
      parts.back().count = static_cast<int>(count);
      start = comma + 1;
    }
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitUsage;
  }
  if (resume && journal.empty()) {
    daemon::log(kName, "error: --resume needs --journal FILE (the journal to replay)");
    return kExitUsage;
  }
  if (!checkpoint.empty() && journal.empty()) {
    daemon::log(kName, "error: --checkpoint needs --journal FILE (the inputs since the last checkpoint go there)");
    return kExitUsage;
  }
  sim::CellConfig cc;
  cc.seed = seed;
  if (field > 0) cc.camera.field = field;
  if (size > 0) cc.camera.size = size;
  try {
    cc.camera.kind = camera_kind_from_string(camera, "--camera");
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitUsage;
  }
  try {
    cc.use_hand(hand);
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: --hand %s: %s", hand.c_str(), e.what());
    return kExitUsage;
  }
  if (cc.tool_changer && !checkpoint.empty()) {
    daemon::log(kName, "error: --hand both with --checkpoint: a cell with the tool changer cannot be checkpointed (its state format "
                "holds one tool); use --journal alone, or one hand");
    return kExitUsage;
  }
  if (!mark.empty()) {
    // BIN[:DX,DY,DEG]
    const char b = mark[0];
    double dx = 0, dy = 0, deg = 30;
    const bool ok_bin = (b == 'A' || b == 'B' || b == 'a' || b == 'b');
    const bool ok_rest = mark.size() == 1 || (mark[1] == ':' && std::sscanf(mark.c_str() + 2, "%lf,%lf,%lf", &dx, &dy, &deg) == 3);
    if (!ok_bin || !ok_rest || !(std::abs(dx) <= 0.15) || !(std::abs(dy) <= 0.15) || !std::isfinite(deg)) {
      daemon::log(kName, "error: --mark '%s': expected BIN[:DX,DY,DEG], BIN A or B, |DX|, |DY| <= 0.15 m, e.g. A:0.05,-0.03,30", mark.c_str());
      return kExitUsage;
    }
    sim::FloorMark& m = cc.marks[b == 'B' || b == 'b' ? 1 : 0];
    m.on = true, m.dx = dx, m.dy = dy, m.angle = deg_to_rad(deg);
  }
  std::unique_ptr<Transport> transport = daemon::start(kName, url);
  std::unique_ptr<sim::Cell> made;
  std::error_code exists_ec;
  // A checkpoint holds the parts: the bins are loaded only when there is none to restore.
  const bool from_checkpoint = resume && !checkpoint.empty() && std::filesystem::exists(checkpoint, exists_ec);
  try {
    made = std::make_unique<sim::Cell>(cc);
    for (int b = 0; b < 2 && !from_checkpoint; ++b) {
      auto r = made->load(b, parts);
      if (!quiet) daemon::log(kName, "bin %c: %d parts dropped, settled %s after %.2f s", "AB"[b], r.dropped, r.settled ? "yes" : "NO", r.settle_time);
    }
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitUsage;
  }
  sim::Cell& cell = *made;
  CellServer server(cell, *transport);
  if (reload) server.enable_reload(parts, same_pile);
  daemon::Heartbeat hb(*transport, kName);
  try {
    server.set_frame_faults(frame_faults);
    if (!checkpoint.empty()) server.set_checkpoint(checkpoint, checkpoint_every);
    if (resume) {
      const bool restored = from_checkpoint && server.restore_checkpoint(checkpoint);
      const std::int64_t at = server.sequence();
      const int n = server.resume(journal);
      if (restored && server.inexact_bodies() > 0)
        daemon::log(kName, "warning: %d bodies' orientation restored to within an ulp, not to the bit: the world goes on from "
                    "almost the dead one's", server.inexact_bodies());
      if (restored)
        daemon::log(kName, "resumed from %s (TICK %lld) and %s: %d inputs replayed, at TICK %lld, t = %.3f s", checkpoint.c_str(),
                    static_cast<long long>(at), journal.c_str(), n, static_cast<long long>(server.sequence()), utime_to_seconds(server.utime()));
      else
        daemon::log(kName, "resumed from %s: %d inputs replayed, at TICK %lld, t = %.3f s", journal.c_str(), n,
                    static_cast<long long>(server.sequence()), utime_to_seconds(server.utime()));
    }
    if (!journal.empty()) server.open_journal(journal, resume);
  } catch (const ConfigError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitUsage;
  } catch (const TransportError& e) {
    daemon::log(kName, "error: %s", e.what());
    return kExitRuntime;
  }
  // Heartbeats also while a long GRANT is being stepped, and four times as often, so that the
  // controller can tell a busy cell from a dead one well within its cell_timeout.
  server.set_busy_hook([&] { hb.maybe_send(server.utime(), heartbeat_t::RUNNING, "", false, 250'000); });
  if (!quiet) daemon::log(kName, "serving the cell on %s", url.c_str());
  server.start();
  int rc = kExitStopped;
  const auto wall0 = std::chrono::steady_clock::now();
  const std::int64_t sim0 = server.utime();
  auto last_progress = std::chrono::steady_clock::now();
  std::int64_t grants = server.grants();
  // The physics' work between RELOADs, logged at each: bench/bench_soak.py sets the sim's CPU per
  // load beside it, to tell a step that grew slower from a load that did more.
  int reloads_logged = server.reloads();
  sim::Cell::Work work_logged = cell.work();
  try {
    while (!daemon::stop_signal().load()) {
      transport->handle(50);
      hb.maybe_send(server.utime(), heartbeat_t::RUNNING);
      if (server.reloads() != reloads_logged) {
        const sim::Cell::Work w = cell.work();
        if (!quiet)
          daemon::log(kName, "reload %d: since the last, %lld physics steps, %lld contact joints, %lld awake part-steps", server.reloads(),
                      static_cast<long long>(w.steps - work_logged.steps), static_cast<long long>(w.contact_joints - work_logged.contact_joints),
                      static_cast<long long>(w.awake_part_steps - work_logged.awake_part_steps));
        reloads_logged = server.reloads(), work_logged = w;
      }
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
      } else if (now - last_progress > std::chrono::milliseconds(resend_ms)) {
        server.repeat_tick();  // a lost TICK, or a controller that is not up yet
        last_progress = now;
      }
    }
  } catch (const TransportError& e) {
    daemon::log(kName, "error: %s", e.what());
    rc = kExitRuntime;
  } catch (const std::exception& e) {
    daemon::log(kName, "error: %s", e.what());
    rc = kExitRuntime;
  }
  daemon::final_heartbeat(hb, kName, rc, server.utime(), "");
  const auto c = cell.census();
  daemon::log(kName, "simulated %.1f s in %lld steps; parts: bin A %d, bin B %d, hand %d, sites %d, out %d", utime_to_seconds(server.utime()),
              static_cast<long long>(server.steps()), c[0], c[1], c[2], c[3] + c[4], c[5]);
  if (reload)
    daemon::log(kName, "reloads: %d (both bins loaded %d times); %d parts in the physics world at the end", server.reloads(),
                server.reloads() + 1, cell.parts_in_world());
  {
    const sim::Cell::Work w = cell.work();
    daemon::log(kName, "physics work: %lld contact joints, %lld awake part-steps in %lld steps", static_cast<long long>(w.contact_joints),
                static_cast<long long>(w.awake_part_steps), static_cast<long long>(w.steps));
  }
  if (!checkpoint.empty()) daemon::log(kName, "checkpoints: %lld written to %s", static_cast<long long>(server.checkpoints()), checkpoint.c_str());
  daemon::log(kName, "messages: %lld ignored (undecodable), %lld repeats answered or dropped, %lld GRANTs held for a missing input",
              static_cast<long long>(server.ignored()), static_cast<long long>(server.repeats()), static_cast<long long>(server.held_grants()));
  return rc;
}
