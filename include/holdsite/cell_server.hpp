// The simulated cell's side of the message protocol: serves a holdsite::sim::Cell over a
// Transport, so that the controller reaches it only through messages (the same in one process
// over memq:// and between processes over UDP).
//
//   HOLDSITE_ARM_COMMAND    → Cell::move_to / guarded_move / open / close / stop
//   HOLDSITE_CAMERA_REQUEST → Cell::render (KIND_CALIBRATION: with the target placed at
//                             calibration_z, then removed) → HOLDSITE_CAMERA_A/B
//   HOLDSITE_CLOCK GRANT    → physics steps until until_utime (or, with stop_on_event, until the
//                             step in which the current command finishes), then
//                             HOLDSITE_ARM_STATUS, HOLDSITE_TRUTH and a TICK
//   HOLDSITE_STATS finished → done()
//
// The sim is the time master: nothing moves between GRANTs. start() sends the first TICK.
#pragma once

#include <cstdint>
#include <string>

#include "holdsite/sim/cell.hpp"
#include "holdsite/transport.hpp"

namespace holdsite {

class CellServer {
 public:
  CellServer(sim::Cell& cell, Transport& transport);
  void start();            // publishes the first TICK (sequence 0)
  void repeat_tick();      // publishes the last TICK again (for lossy transports, while waiting)
  bool done() const { return done_; }        // the controller reported the session finished
  std::int64_t utime() const;                // simulated time, µs
  std::int64_t steps() const { return steps_; }
  std::int64_t grants() const { return grants_; }
  const std::string& last_refusal() const { return refusal_; }
  // Ids of parts that were ever reported in the hand together (double picks), for the summary.
  int max_held() const { return max_held_; }

 private:
  void on_command(const std::uint8_t* d, std::size_t n);
  void on_request(const std::uint8_t* d, std::size_t n);
  void on_clock(const std::uint8_t* d, std::size_t n);
  void on_stats(const std::uint8_t* d, std::size_t n);
  bool current_done(const sim::RobotStatus& s) const;
  void publish_state(std::int64_t sequence);

  sim::Cell& cell_;
  Transport& transport_;
  int command_id_ = 0;         // the controller's id of the current command
  int sim_id_ = 0;             // the cell's id for it
  bool on_gripper_ = false;    // it runs on the gripper channel
  bool rejected_ = false;
  std::int64_t done_utime_ = -1;
  std::int64_t last_seq_ = -1;
  std::int64_t steps_ = 0, grants_ = 0;
  int frames_[2][2] = {{0, 0}, {0, 0}};
  int max_held_ = 0;
  bool done_ = false;
  std::string refusal_;
};

}  // namespace holdsite
