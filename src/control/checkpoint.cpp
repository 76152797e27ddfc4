// The controller's checkpoint: a text file a restarted holdsited resumes from (holdsited --resume).
//
// Line-oriented, one record per line, numbers printed with 17 significant digits so that the
// camera models come back bit for bit:
//   holdsite-checkpoint 3
//   image W H
//   ids NEXT_COMMAND NEXT_REQUEST
//   counters IGNORED BAD_FRAMES RETRANSMITS OUTAGES RESUMES VISION_UTIME
//   stats <every CycleStats number, in declaration order>
//   failure <the failure text, may be empty>
//   position BIN CONSUMED_A CONSUMED_B OUTSIDE_A OUTSIDE_B LOADS_DONE RELEASING ATTEMPT
//   release IMAGE_INDEX X_PX Y_PX ANGLE_DEG STOP_X STOP_Y STOP_Z HELD_AT_LIFT FIRST_HELD ATTEMPT_START
//     (the delivery's grasp_result while RELEASING, zeros otherwise)
//   reload RELOADING COMMAND_ID (a RELOAD sent, with that id)
//   camera BIN, then the model's block exactly as a calibration file holds it (CameraModel::save:
//     camera_model 1 ... end camera_model), one per calibrated bin
//   memory BIN DROPPED COUNT, then COUNT lines: site X Y FAILURES IMAGES_LEFT PERMANENT
//   end
//
// Older versions are refused with a message saying so rather than read, since the session one holds
// is also restarted cleanly without it (holdsite run starts a new session): version 2 had no
// 'release' and 'reload' lines (a delivery the resumed controller finished published no
// grasp_result; one killed during a RELOAD reloaded once more), version 1
// held each camera model as one line of coefficients, a second serialization of the same thing.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "holdsite/control/controller.hpp"
#include "holdsite/error.hpp"
#include "holdsite/transport/transport.hpp"

namespace holdsite {

namespace {
constexpr const char* kMagic = "holdsite-checkpoint";
constexpr int kVersion = 3;
}  // namespace

void Controller::write_checkpoint(const std::string& path) const {
  const CycleStats& s = cycle_.stats();
  const CyclePosition p = cycle_.position();
  std::ostringstream o;
  o << kMagic << ' ' << kVersion << '\n';
  o << "image " << config_.image_width << ' ' << config_.image_height << '\n';
  o << "ids " << next_command_ << ' ' << next_request_ << '\n';
  o << "counters " << ignored_ << ' ' << bad_frames_ << ' ' << retransmits_ << ' ' << outages_ << ' ' << resumes_ << ' '
    << vision_.total_utime() << '\n';
  o << "stats " << s.images << ' ' << s.image_cycles << ' ' << s.attempts << ' ' << s.removed_at[0] << ' ' << s.removed_at[1] << ' '
    << s.removed_at[2] << ' ' << s.not_removed << ' ' << s.parts_removed << ' ' << s.double_picks << ' ' << s.overruns << ' '
    << s.calibrations << ' ' << s.timeouts << ' ' << s.outside_bin << ' ' << s.arm_utime << ' ' << s.start_utime << ' '
    << s.end_utime << ' ' << s.bin_empty[0] << ' ' << s.bin_empty[1] << ' ' << s.finished << '\n';
  o << "failure " << s.failure << '\n';
  o << "position " << p.bin << ' ' << p.consumed_index[0] << ' ' << p.consumed_index[1] << ' ' << p.outside_only[0] << ' '
    << p.outside_only[1] << ' ' << p.loads_done << ' ' << p.releasing << ' ' << p.attempt << '\n';
  o << std::setprecision(17);  // the grasp_result's numbers come back as the dead controller had them
  o << "release " << p.image_index << ' ' << p.site_cx << ' ' << p.site_cy << ' ' << p.site_angle_deg << ' ' << p.stop_position[0] << ' '
    << p.stop_position[1] << ' ' << p.stop_position[2] << ' ' << p.held_at_lift << ' ' << p.first_held << ' ' << p.attempt_start << '\n';
  o << "reload " << p.reloading << ' ' << p.reload_command << '\n';
  for (int b = 0; b < 2; ++b)
    if (cycle_.camera(b).valid()) {
      o << "camera " << b << '\n';
      cycle_.camera(b).save(o);
    }
  for (int b = 0; b < 2; ++b) {
    const FailureMemory& m = vision_.memory(b);
    o << "memory " << b << ' ' << m.dropped() << ' ' << m.size() << '\n';
    for (int i = 0; i < m.size(); ++i) {
      const FailureSite& f = m.site(i);
      o << "site " << f.x << ' ' << f.y << ' ' << f.failures << ' ' << f.images_left << ' ' << f.permanent << '\n';
    }
  }
  o << "end\n";
  // A kill between the two steps leaves the previous checkpoint whole: rename is atomic.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    f << o.str();
    f.flush();
    if (!f) throw TransportError("checkpoint " + tmp + ": cannot write the file");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw TransportError("checkpoint " + path + ": cannot rename " + tmp + " to it: " + ec.message());
  ++checkpoints_;
}

void Controller::resume_from(const std::string& path) {
  if (config_.arm.both()) throw ConfigError("--resume " + path + ": [arm] hand = \"both\" sessions are not checkpointed (set_checkpoint)");
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw ConfigError("--resume " + path + ": is a directory, not a checkpoint");
  std::ifstream f(path);
  if (!f) throw ConfigError("--resume " + path + ": cannot open the file");
  int lineno = 0;
  std::string line;
  const auto fail = [&](const std::string& why) {
    return ConfigError("--resume " + path + ":" + std::to_string(lineno) + ": " + why + " (a checkpoint written by holdsited --checkpoint)");
  };
  const auto next = [&](const char* tag) -> std::istringstream {
    if (!std::getline(f, line)) throw fail(std::string("ends before its '") + tag + "' line");
    ++lineno;
    std::istringstream in(line);
    std::string t;
    in >> t;
    if (t != tag) throw fail(std::string("expected a '") + tag + "' line, got '" + line.substr(0, 40) + "'");
    return in;
  };
  const auto check = [&](std::istringstream& in) {
    if (in.fail()) throw fail("bad numbers in '" + line.substr(0, 60) + "'");
  };
  {
    auto in = next(kMagic);
    int v = 0;
    in >> v;
    check(in);
    if (v == 1 || v == 2)
      throw fail("version " + std::to_string(v) + ", written by an older holdsited (" +
                 (v == 1 ? "camera models as coefficient lines" : "no release and reload records") + "); this holdsited reads version " +
                 std::to_string(kVersion) + " only: start the session again");
    if (v != kVersion) throw fail("version " + std::to_string(v) + ", this holdsited reads " + std::to_string(kVersion));
  }
  {
    auto in = next("image");
    int w = 0, h = 0;
    in >> w >> h;
    check(in);
    if (w != config_.image_width || h != config_.image_height)
      throw fail("written for " + std::to_string(w) + " x " + std::to_string(h) + " images, this configuration has " +
                 std::to_string(config_.image_width) + " x " + std::to_string(config_.image_height) + " (session.image_width/height)");
  }
  int next_command = 0, next_request = 0;
  {
    auto in = next("ids");
    in >> next_command >> next_request;
    check(in);
  }
  std::int64_t vision_utime = 0;
  int resumes = 0;
  {
    auto in = next("counters");
    in >> ignored_ >> bad_frames_ >> retransmits_ >> outages_ >> resumes >> vision_utime;
    check(in);
  }
  CycleStats s;
  {
    auto in = next("stats");
    in >> s.images >> s.image_cycles >> s.attempts >> s.removed_at[0] >> s.removed_at[1] >> s.removed_at[2] >> s.not_removed >>
        s.parts_removed >> s.double_picks >> s.overruns >> s.calibrations >> s.timeouts >> s.outside_bin >> s.arm_utime >>
        s.start_utime >> s.end_utime >> s.bin_empty[0] >> s.bin_empty[1] >> s.finished;
    check(in);
  }
  {
    auto in = next("failure");
    std::getline(in, s.failure);
    if (!s.failure.empty() && s.failure[0] == ' ') s.failure.erase(0, 1);
    if (s.finished || !s.failure.empty()) throw fail("the session it holds has ended" + (s.failure.empty() ? std::string() : ": " + s.failure));
  }
  CyclePosition p;
  {
    auto in = next("position");
    in >> p.bin >> p.consumed_index[0] >> p.consumed_index[1] >> p.outside_only[0] >> p.outside_only[1] >> p.loads_done >> p.releasing >>
        p.attempt;
    check(in);
  }
  {
    auto in = next("release");
    in >> p.image_index >> p.site_cx >> p.site_cy >> p.site_angle_deg >> p.stop_position[0] >> p.stop_position[1] >> p.stop_position[2] >>
        p.held_at_lift >> p.first_held >> p.attempt_start;
    check(in);
  }
  {
    auto in = next("reload");
    in >> p.reloading >> p.reload_command;
    check(in);
  }
  CameraModel cams[2];
  std::vector<FailureSite> sites[2];
  std::uint64_t dropped[2] = {0, 0};
  bool memory_seen[2] = {false, false};
  for (;;) {
    if (!std::getline(f, line)) throw fail("ends before its 'end' line (cut short?)");
    ++lineno;
    std::istringstream in(line);
    std::string tag;
    in >> tag;
    if (tag == "end") break;
    int bin = -1;
    in >> bin;
    if (bin != 0 && bin != 1) throw fail("'" + tag + "' for bin " + std::to_string(bin) + " (expected 0 or 1)");
    if (tag == "camera") {
      if (!(in >> std::ws).eof()) throw fail("'camera' takes only the bin; its model follows on the next lines");
      // The block a calibration file holds, read by the one reader of it; its line numbers are
      // counted from the 'camera' line.
      const int at = lineno;
      std::string block;
      for (;;) {
        if (!std::getline(f, line)) throw fail("ends inside the camera model of bin " + std::to_string(bin) + " (cut short?)");
        ++lineno;
        block += line + '\n';
        if (line.rfind("end camera_model", 0) == 0) break;
      }
      try {
        cams[bin] = CameraModel::from_text(block, "--resume " + path + ":" + std::to_string(at) + ": the camera model of bin " + std::to_string(bin) +
                                                      " (lines counted from there)");
      } catch (const CalibrationError& e) {
        throw ConfigError(std::string(e.what()) + " (a checkpoint written by holdsited --checkpoint)");
      }
    } else if (tag == "memory") {
      int n = 0;
      in >> dropped[bin] >> n;
      check(in);
      if (n < 0 || n > config_.memory.capacity) throw fail(std::to_string(n) + " failure sites, memory.capacity is " + std::to_string(config_.memory.capacity));
      memory_seen[bin] = true;
      for (int i = 0; i < n; ++i) {
        auto si = next("site");
        FailureSite fs;
        si >> fs.x >> fs.y >> fs.failures >> fs.images_left >> fs.permanent;
        check(si);
        sites[bin].push_back(fs);
      }
    } else {
      throw fail("unknown record '" + tag + "'");
    }
  }
  if (!cams[0].valid() || !cams[1].valid()) throw fail("holds no camera model for bin " + std::string(cams[0].valid() ? "B" : "A") + " (checkpointed before calibration)");
  if (!memory_seen[0] || !memory_seen[1]) throw fail("holds no failure memory for both bins");
  for (int b = 0; b < 2; ++b) vision_.memory_for_restore(b).restore(sites[b], dropped[b]);
  vision_.add_prior_utime(vision_utime);
  cycle_.resume(cams[0], cams[1], s, p);
  next_command_ = next_command;
  next_request_ = next_request;
  resumes_ = resumes + 1;
  resuming_ = true;
  // The first step writes one at once: a kill before the next safe point must resume as restart
  // resumes_ + 1, with the ids this process adopted.
  checkpoint_epoch_ = cycle_.epoch() - 1;
}

}  // namespace holdsite
