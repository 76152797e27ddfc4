// The simulated cell's side of the message protocol: serves a holdsite::sim::Cell over a
// Transport, so that the controller reaches it only through messages (the same in one process
// over memq:// and between processes over UDP).
//
//   HOLDSITE_ARM_COMMAND    → Cell::move_to / guarded_move / open / close / stop
//   HOLDSITE_CAMERA_REQUEST → Cell::render (KIND_CALIBRATION: with the target held by the hand,
//                             Cell::hold_calibration_target) → HOLDSITE_CAMERA_INFO (which
//                             camera: size, pose fingerprint), then HOLDSITE_CAMERA_A/B
//   HOLDSITE_CLOCK GRANT    → physics steps until until_utime (or, with stop_on_event, until the
//                             step in which the current command finishes), then
//                             HOLDSITE_ARM_STATUS, HOLDSITE_TRUTH and a TICK
//   HOLDSITE_STATS finished → done()
//
// The sim is the time master: nothing moves between GRANTs. start() sends the first TICK.
//
// Lossy transports (docs/messages.md, "Lockstep protocol"): commands and requests are executed
// strictly in id order (a later one waits for a missing earlier one), repeats are answered from a
// cache, and a GRANT is obeyed only once the command and request it names have been executed; so
// the same seed gives the same session whatever datagrams were lost, repeated or reordered.
//
// Restart: every input the cell acts on can be appended to a journal; a new process that
// replays it (same seed and parts) reaches the same world bit for bit and carries on from the
// last TICK (holdsite-sim --journal FILE --resume). With checkpoints (--checkpoint FILE) the
// journal holds only the inputs since the last one, and a new process restores the checkpoint
// and replays those (Cell::save_state): the same world, a bounded replay.
#pragma once

#include <cstdint>
#include <cstdio>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "holdsite/sim/cell.hpp"
#include "holdsite/transport/transport.hpp"

namespace holdsite {

// Faults the cell's camera can be told to produce (tests, docs/faults.md).
enum class FrameFault : std::uint8_t { None = 0, Blank = 1, Saturated = 2, WrongSize = 3, Missing = 4 };
const char* to_string(FrameFault f);

class CellServer {
 public:
  CellServer(sim::Cell& cell, Transport& transport);
  ~CellServer();
  void start();            // publishes the last TICK (sequence 0, or the journal's last after resume())
  void repeat_tick();      // publishes the last TICK again (for lossy transports, while waiting)
  bool done() const { return done_; }        // the controller reported the session finished
  std::int64_t utime() const;                // simulated time, µs
  std::int64_t steps() const { return steps_; }
  std::int64_t grants() const { return grants_; }
  std::int64_t sequence() const { return last_seq_; }
  const std::string& last_refusal() const { return refusal_; }
  // Ids of parts that were ever reported in the hand together (double picks), for the summary.
  int max_held() const { return max_held_; }

  // Bin frames to spoil, "A3:blank,B2:saturated,A5:size,B4:missing" (bin, image_index, fault).
  // Throws ConfigError naming the item.
  void set_frame_faults(const std::string& spec);
  // Appends every input acted on to `path` (created or truncated unless `append`).
  void open_journal(const std::string& path, bool append = false);
  // Replays a journal without publishing anything; returns the inputs replayed. A truncated
  // last record (the process died while writing it) is ignored, and so is every input this
  // server has already acted on (a checkpoint's), so a journal older than the checkpoint is
  // harmless. Throws TransportError naming the file when it cannot be read.
  int resume(const std::string& path);
  // Checkpoints (holdsite-sim --checkpoint FILE): after every `every`-th GRANT, the cell's and this
  // server's state to FILE (FILE.tmp renamed over it: a kill leaves the last whole one), and then
  // the journal is emptied, so that it holds only the inputs since (a bounded stretch to replay).
  void set_checkpoint(const std::string& path, int every = 1);
  void write_checkpoint() const;
  // Restores a checkpoint into a cell that has loaded nothing; false if `path` does not exist (the
  // process died before its first one: replay the whole journal instead). Throws ConfigError
  // naming the file when it cannot be used. Then resume() replays the journal's inputs since.
  bool restore_checkpoint(const std::string& path);
  std::int64_t checkpoints() const { return checkpoints_; }
  int inexact_bodies() const { return inexact_; }  // Cell::restore_state's count, after a restore
  // Lets the controller's RELOAD command load both bins again with `parts` (a soak: many loads
  // through one session); without it RELOAD is refused. `same_pile`: every reload drops the
  // first load's piles again, so each load is the same work and a soak's change in time per
  // cycle is drift, not a different pile.
  void enable_reload(const std::vector<sim::PartCount>& parts, bool same_pile = false) {
    reload_parts_ = parts, reload_ = true, same_pile_ = same_pile;
  }
  int reloads() const { return reloads_; }
  // Called about every 100 physics steps inside a long GRANT (heartbeats while busy).
  void set_busy_hook(std::function<void()> hook) { busy_ = std::move(hook); }

  // What the cell survived: undecodable messages, repeats answered or ignored, GRANTs held back
  // for a missing command or request.
  std::int64_t ignored() const { return ignored_; }
  std::int64_t repeats() const { return repeats_; }
  std::int64_t held_grants() const { return held_grants_; }

 private:
  void on_command(const std::uint8_t* d, std::size_t n);
  void on_request(const std::uint8_t* d, std::size_t n);
  void on_clock(const std::uint8_t* d, std::size_t n);
  void on_stats(const std::uint8_t* d, std::size_t n);
  void execute_command(const std::vector<std::uint8_t>& raw);
  void serve_request(const std::vector<std::uint8_t>& raw);
  bool current_done(const sim::RobotStatus& s) const;
  void publish_state(std::int64_t sequence);
  void journal(const char* channel, const std::uint8_t* d, std::size_t n);
  void publish(const char* channel, const std::vector<std::uint8_t>& bytes);

  sim::Cell& cell_;
  Transport& transport_;
  int command_id_ = 0;         // the controller's id of the current command
  int sim_id_ = 0;             // the cell's id for it
  bool on_gripper_ = false;    // it runs on the gripper channel
  bool rejected_ = false;
  bool stopped_idle_ = false;  // a STOP that found no arm motion to stop
  std::int64_t done_utime_ = -1;
  std::int64_t last_seq_ = -1;
  std::int64_t steps_ = 0, grants_ = 0;
  int frames_[2][2] = {{0, 0}, {0, 0}};
  int max_held_ = 0;
  bool done_ = false;
  std::string refusal_;
  int last_request_ = 0;       // highest request id served (requests are served in id order)
  int tick_request_ = 0;       // the request id the first copy of the last TICK carried
  int confirmed_request_ = 0;  // every frame up to this one has reached the controller
  std::map<int, std::vector<std::uint8_t>> early_commands_, early_requests_;  // ahead of a gap
  std::deque<std::pair<int, std::vector<std::uint8_t>>> served_;  // (request id, frame bytes; empty: none sent)
  std::map<std::pair<int, int>, FrameFault> faults_;
  std::FILE* journal_ = nullptr;
  std::string checkpoint_path_;
  int checkpoint_every_ = 1;
  mutable std::int64_t checkpoints_ = 0;
  int inexact_ = 0;
  bool muted_ = false;         // replaying: change the world, publish nothing
  std::function<void()> busy_;
  std::int64_t ignored_ = 0, repeats_ = 0, held_grants_ = 0;
  bool reload_ = false, same_pile_ = false;
  std::vector<sim::PartCount> reload_parts_;
  int reloads_ = 0;
};

}  // namespace holdsite
