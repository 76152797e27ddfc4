#include "holdsite/sim/cell_server.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>

#include <unistd.h>

#include <holdsite/arm_command_t.hpp>
#include <holdsite/arm_status_t.hpp>
#include <holdsite/camera_info_t.hpp>
#include <holdsite/camera_request_t.hpp>
#include <holdsite/cell_truth_t.hpp>
#include <holdsite/clock_t.hpp>
#include <holdsite/cycle_stats_t.hpp>
#include <holdsite/image_t.hpp>

#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

namespace {
using Cmd = holdsite::arm_command_t;
using St = holdsite::arm_status_t;

constexpr std::size_t kServedCache = 16;  // frames kept to answer repeated requests

std::int8_t stop_reason(const std::string& r, bool gripper) {
  if (gripper) return r == "blocked" ? St::STOP_BLOCKED : St::STOP_REACHED;  // opened, holding, closed_empty, stopped
  if (r == "reached" || r == "stopped") return St::STOP_REACHED;
  if (r == "proximity") return St::STOP_PROXIMITY;
  if (r == "depth_limit") return St::STOP_LIMIT;
  if (r == "overload") return St::STOP_OVERLOAD;
  if (r == "blocked") return St::STOP_BLOCKED;
  return St::STOP_NONE;
}

}  // namespace

const char* to_string(FrameFault f) {
  switch (f) {
    case FrameFault::None: return "none";
    case FrameFault::Blank: return "blank";
    case FrameFault::Saturated: return "saturated";
    case FrameFault::WrongSize: return "size";
    case FrameFault::Missing: return "missing";
  }
  return "?";
}

CellServer::CellServer(sim::Cell& cell, Transport& transport) : cell_(cell), transport_(transport) {
  transport_.subscribe_raw(channel::kArmCommand, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_command(d, n); });
  transport_.subscribe_raw(channel::kCameraRequest, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_request(d, n); });
  transport_.subscribe_raw(channel::kClock, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_clock(d, n); });
  transport_.subscribe_raw(channel::kStats, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_stats(d, n); });
}

CellServer::~CellServer() {
  if (journal_) std::fclose(journal_);
}

std::int64_t CellServer::utime() const { return seconds_to_utime(cell_.time()); }

void CellServer::start() {
  if (last_seq_ < 0) last_seq_ = 0, tick_request_ = last_request_;
  publish_state(last_seq_);
}

void CellServer::repeat_tick() {
  if (last_seq_ >= 0) publish_state(last_seq_);
}

void CellServer::set_frame_faults(const std::string& spec) {
  std::size_t start = 0;
  while (start < spec.size()) {
    const std::size_t comma = std::min(spec.find(',', start), spec.size());
    const std::string item = spec.substr(start, comma - start);
    start = comma + 1;
    if (item.empty()) continue;
    const std::size_t colon = item.find(':');
    const std::string where = item.substr(0, colon), what = colon == std::string::npos ? "" : item.substr(colon + 1);
    const auto bad = [&] {
      return ConfigError("frame fault '" + item + "': expected BIN INDEX:KIND, e.g. A3:blank (bin A or B, bin image index >= 0, kind blank, saturated, size or missing)");
    };
    if (where.size() < 2 || (where[0] != 'A' && where[0] != 'B' && where[0] != 'a' && where[0] != 'b')) throw bad();
    char* end = nullptr;
    const long index = std::strtol(where.c_str() + 1, &end, 10);
    if (*end != '\0' || index < 0) throw bad();
    FrameFault f;
    if (what == "blank") f = FrameFault::Blank;
    else if (what == "saturated") f = FrameFault::Saturated;
    else if (what == "size") f = FrameFault::WrongSize;
    else if (what == "missing") f = FrameFault::Missing;
    else throw bad();
    faults_[{where[0] == 'B' || where[0] == 'b' ? 1 : 0, static_cast<int>(index)}] = f;
  }
}

void CellServer::open_journal(const std::string& path, bool append) {
  if (journal_) std::fclose(journal_);
  journal_ = std::fopen(path.c_str(), append ? "ab" : "wb");
  if (!journal_) throw TransportError("--journal " + path + ": cannot open the file for writing");
}

void CellServer::journal(const char* ch, const std::uint8_t* d, std::size_t n) {
  if (!journal_ || muted_) return;
  // One buffer, one write, then flush: a killed process leaves whole records (or a torn last one,
  // which resume() drops) in the kernel's page cache.
  const std::uint32_t cl = static_cast<std::uint32_t>(std::strlen(ch)), dl = static_cast<std::uint32_t>(n);
  std::vector<std::uint8_t> rec(8 + cl + dl);
  std::memcpy(rec.data(), &cl, 4);
  std::memcpy(rec.data() + 4, ch, cl);
  std::memcpy(rec.data() + 4 + cl, &dl, 4);
  std::memcpy(rec.data() + 8 + cl, d, dl);
  std::fwrite(rec.data(), 1, rec.size(), journal_);
  std::fflush(journal_);
}

namespace {
// Version 2: with the served frames the controller may not have yet (version 1 had none: a restored
// sim answered a repeat of such a request with nothing).
constexpr const char* kCheckpointMagic = "holdsite-sim-checkpoint 2\n";

template <typename T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
}  // namespace

void CellServer::set_checkpoint(const std::string& path, int every) {
  if (every < 1) throw ConfigError("--checkpoint-every " + std::to_string(every) + ": expected an integer >= 1");
  checkpoint_path_ = path;
  checkpoint_every_ = every;
}

void CellServer::write_checkpoint() const {
  std::string out = kCheckpointMagic;
  // Frames of requests after the one the last TICK acted on carried: the controller may still ask
  // for them again (their datagram lost), and the answer must be the same bytes. The earlier ones
  // it had, or it would not have granted (docs/messages.md, "Lockstep protocol").
  std::uint32_t unconfirmed = 0;
  for (const auto& s : served_) unconfirmed += s.first > confirmed_request_;
  put(out, confirmed_request_);
  put(out, tick_request_);
  put(out, unconfirmed);
  for (const auto& [id, bytes] : served_)
    if (id > confirmed_request_) {
      put(out, id);
      put(out, static_cast<std::uint32_t>(bytes.size()));
      out.append(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    }
  for (const int v : {command_id_, sim_id_, last_request_, max_held_, reloads_, frames_[0][0], frames_[0][1], frames_[1][0], frames_[1][1]})
    put(out, v);
  for (const bool v : {on_gripper_, rejected_, stopped_idle_}) put(out, v);
  for (const std::int64_t v : {done_utime_, last_seq_, steps_, grants_, ignored_, repeats_, held_grants_}) put(out, v);
  put(out, static_cast<std::uint32_t>(refusal_.size()));
  out += refusal_;
  const std::string cell = cell_.save_state();
  put(out, static_cast<std::uint64_t>(cell.size()));
  out += cell;
  const std::string tmp = checkpoint_path_ + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) throw TransportError("--checkpoint " + checkpoint_path_ + ": cannot write " + tmp);
  const bool ok = std::fwrite(out.data(), 1, out.size(), f) == out.size();
  if (std::fclose(f) != 0 || !ok) throw TransportError("--checkpoint " + checkpoint_path_ + ": cannot write " + tmp);
  std::error_code ec;
  std::filesystem::rename(tmp, checkpoint_path_, ec);  // atomic: a kill leaves the old one or the new one
  if (ec) throw TransportError("--checkpoint " + checkpoint_path_ + ": cannot rename " + tmp + " to it: " + ec.message());
  ++checkpoints_;
  // Only now may the inputs it holds leave the journal; a kill before this line leaves them in
  // it, and resume() skips them.
  if (journal_) {
    std::fflush(journal_);
    // Back to the start too: a stream opened "wb" would write on at its old offset, leaving a hole.
    if (ftruncate(fileno(journal_), 0) != 0 || std::fseek(journal_, 0, SEEK_SET) != 0)
      throw TransportError("--journal: cannot empty it after a checkpoint");
  }
}

bool CellServer::restore_checkpoint(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return false;
  const std::string where = "--checkpoint " + path;
  if (std::filesystem::is_directory(path, ec)) throw ConfigError(where + ": is a directory, not a checkpoint");
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw ConfigError(where + ": cannot open the file");
  std::string b;
  char buf[65536];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) b.append(buf, n);
  std::fclose(f);
  std::size_t at = std::strlen(kCheckpointMagic);
  if (b.compare(0, at, kCheckpointMagic) != 0)
    throw ConfigError(where + (b.compare(0, at - 2, kCheckpointMagic, at - 2) == 0
                                   ? ": written by an older holdsite-sim (another checkpoint version): start the session again"
                                   : ": not a holdsite-sim checkpoint (it starts with something else)"));
  const auto get = [&](auto& v) {
    if (at + sizeof v > b.size()) throw ConfigError(where + ": cut short at byte " + std::to_string(b.size()));
    std::memcpy(&v, b.data() + at, sizeof v);
    at += sizeof v;
  };
  std::uint32_t unconfirmed = 0;
  get(confirmed_request_);
  get(tick_request_);
  get(unconfirmed);
  if (unconfirmed > kServedCache) throw ConfigError(where + ": damaged (" + std::to_string(unconfirmed) + " served frames)");
  served_.clear();
  for (std::uint32_t i = 0; i < unconfirmed; ++i) {
    int id = 0;
    std::uint32_t size = 0;
    get(id);
    get(size);
    if (at + size > b.size()) throw ConfigError(where + ": cut short in a served frame");
    served_.emplace_back(id, std::vector<std::uint8_t>(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + size)));
    at += size;
  }
  for (int* v : {&command_id_, &sim_id_, &last_request_, &max_held_, &reloads_, &frames_[0][0], &frames_[0][1], &frames_[1][0], &frames_[1][1]})
    get(*v);
  for (bool* v : {&on_gripper_, &rejected_, &stopped_idle_}) get(*v);
  for (std::int64_t* v : {&done_utime_, &last_seq_, &steps_, &grants_, &ignored_, &repeats_, &held_grants_}) get(*v);
  std::uint32_t n = 0;
  get(n);
  if (n > 4096 || at + n > b.size()) throw ConfigError(where + ": damaged (the refusal text)");
  refusal_.assign(b, at, n);
  at += n;
  std::uint64_t cell = 0;
  get(cell);
  if (cell != b.size() - at) throw ConfigError(where + ": damaged or cut short (the cell's state is not the rest of the file)");
  inexact_ = cell_.restore_state(b.substr(at), where);
  return true;
}

int CellServer::resume(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw TransportError("--journal " + path + ": cannot open the file to resume from");
  muted_ = true;
  int count = 0;
  long good = 0;
  for (;;) {
    std::uint32_t cl = 0, dl = 0;
    if (std::fread(&cl, 4, 1, f) != 1 || cl > 64) break;
    std::string ch(cl, '\0');
    if (std::fread(ch.data(), 1, cl, f) != cl || std::fread(&dl, 4, 1, f) != 1 || dl > (64u << 20)) break;
    std::vector<std::uint8_t> d(dl);
    if (std::fread(d.data(), 1, dl, f) != dl) break;
    good = std::ftell(f);
    const std::int64_t before = grants_ + command_id_ + last_request_;
    // What a checkpoint already holds is skipped (ids and sequences only grow).
    if (ch == channel::kArmCommand) {
      holdsite::arm_command_t c{};
      if (decode(d.data(), d.size(), c) && c.command_id > command_id_) execute_command(d);
    } else if (ch == channel::kCameraRequest) {
      holdsite::camera_request_t q{};
      if (decode(d.data(), d.size(), q) && q.request_id > last_request_) serve_request(d);
    } else if (ch == channel::kClock) {
      holdsite::clock_t c{};
      if (decode(d.data(), d.size(), c) && c.sequence > last_seq_) on_clock(d.data(), d.size());
    }
    if (grants_ + command_id_ + last_request_ != before) ++count;
  }
  std::fclose(f);
  muted_ = false;
  std::filesystem::resize_file(path, static_cast<std::uintmax_t>(good));  // drop a torn last record before appending
  return count;
}

void CellServer::publish(const char* ch, const std::vector<std::uint8_t>& bytes) {
  if (!muted_) transport_.publish_raw(ch, bytes.data(), bytes.size());
}

void CellServer::on_command(const std::uint8_t* d, std::size_t n) {
  holdsite::arm_command_t c{};
  if (!decode(d, n, c)) return void(++ignored_);
  if (c.command_id <= command_id_ || early_commands_.count(c.command_id)) return void(++repeats_);
  early_commands_[c.command_id].assign(d, d + n);
  // In id order: a command waits for every earlier one (the controller repeats lost ones).
  for (auto it = early_commands_.begin(); it != early_commands_.end() && it->first == command_id_ + 1; it = early_commands_.erase(it))
    execute_command(it->second);
}

void CellServer::execute_command(const std::vector<std::uint8_t>& raw) {
  holdsite::arm_command_t c{};
  if (!decode(raw.data(), raw.size(), c)) return;
  journal(channel::kArmCommand, raw.data(), raw.size());
  command_id_ = c.command_id;
  done_utime_ = -1;
  rejected_ = false;
  sim::CommandReply r;
  switch (c.kind) {
    case Cmd::MOVE:
      r = cell_.move_to(c.position[0], c.position[1], c.position[2], c.wrist_rad, c.abort_on_overload), on_gripper_ = false;
      break;
    case Cmd::GUARDED_MOVE:
      r = cell_.guarded_move({c.direction[0], c.direction[1], c.direction[2]}, c.max_distance, c.max_speed, c.abort_on_overload),
      on_gripper_ = false;
      break;
    case Cmd::OPEN: r = cell_.open(c.gripper_width), on_gripper_ = true; break;
    case Cmd::CLOSE: r = cell_.close(c.gripper_force), on_gripper_ = true; break;
    case Cmd::STOP: r = cell_.stop(), on_gripper_ = false; break;
    case Cmd::TOOL_PJ: r = cell_.change_tool(models::kChangerTools[0]->name), on_gripper_ = true; break;
    case Cmd::TOOL_VACUUM: r = cell_.change_tool(models::kChangerTools[1]->name), on_gripper_ = true; break;
    case Cmd::RELOAD:
      on_gripper_ = false;
      if (!reload_) {
        r.accepted = false, r.reason = "RELOAD: this cell was not started with --reload";
        break;
      }
      for (int b = 0; b < 2; ++b) cell_.load(b, reload_parts_, same_pile_ ? b + 1 : 0);
      ++reloads_;
      r.accepted = true, r.id = 0;
      break;
    default: r.accepted = false, r.reason = "unknown command kind " + std::to_string(c.kind);
  }
  sim_id_ = r.id;
  // A STOP with no arm motion running has nothing to wait for: it is done at once.
  stopped_idle_ = (c.kind == Cmd::STOP || c.kind == Cmd::RELOAD) && r.accepted && r.id == 0;
  if (!r.accepted) {
    rejected_ = true;
    refusal_ = r.reason;
    done_utime_ = utime();
  }
}

void CellServer::on_request(const std::uint8_t* d, std::size_t n) {
  holdsite::camera_request_t q{};
  if (!decode(d, n, q) || (q.bin != 0 && q.bin != 1) || q.request_id <= 0) return void(++ignored_);
  if (q.request_id <= last_request_) {
    // A repeat: the frame may have been lost; send the same bytes again, never a new exposure.
    ++repeats_;
    for (const auto& [id, bytes] : served_)
      if (id == q.request_id && !bytes.empty()) publish(channel::kCamera[q.bin], bytes);
    return;
  }
  if (early_requests_.count(q.request_id)) return void(++repeats_);
  early_requests_[q.request_id].assign(d, d + n);
  for (auto it = early_requests_.begin(); it != early_requests_.end() && it->first == last_request_ + 1; it = early_requests_.erase(it))
    serve_request(it->second);
}

void CellServer::serve_request(const std::vector<std::uint8_t>& raw) {
  holdsite::camera_request_t q{};
  if (!decode(raw.data(), raw.size(), q)) return;
  journal(channel::kCameraRequest, raw.data(), raw.size());
  last_request_ = q.request_id;
  const bool calib = q.kind == holdsite::image_t::KIND_CALIBRATION;
  // The target is in the hand: the camera sees it where the hand is, whatever the request says
  // (its calibration_z is what the controller believes, echoed in the frame).
  if (calib) cell_.hold_calibration_target(q.bin, true);
  sim::Frame f = cell_.render(q.bin);
  if (calib) cell_.hold_calibration_target(q.bin, false);
  holdsite::image_t im{};
  im.utime = utime();
  im.request_id = q.request_id;
  im.bin = q.bin;
  im.kind = q.kind;
  im.image_index = frames_[q.bin][calib ? 1 : 0]++;
  im.calibration_z = calib ? q.calibration_z : 0.0;
  im.width = static_cast<std::int16_t>(f.size);
  im.height = static_cast<std::int16_t>(f.size);
  const sim::CameraParams& cp = cell_.config().camera;
  // A depth camera's bin frames are its depth; its calibration frames its infrared image (the
  // stereo reference imager the depth is registered to: the dots show there, not in depth).
  const bool depth = cp.kind == CameraKind::Depth && !calib;
  im.format = depth ? holdsite::image_t::FORMAT_DEPTH16
                    : cp.kind == CameraKind::Depth ? holdsite::image_t::FORMAT_IR8 : holdsite::image_t::FORMAT_GRAY8;
  im.depth_mm_per_count = depth ? cp.depth_mm_per_count : 0.0;
  im.data = std::move(f.gray);
  FrameFault fault = FrameFault::None;
  if (!calib) {
    auto it = faults_.find({q.bin, im.image_index});
    if (it != faults_.end()) fault = it->second;
  }
  if (depth) {
    std::vector<std::uint16_t>& c = f.depth_counts;
    // A blank or over-exposed depth camera finds no matches: no data anywhere.
    if (fault == FrameFault::Blank || fault == FrameFault::Saturated) std::fill(c.begin(), c.end(), std::uint16_t{0});
    int side = f.size, step = 1;
    if (fault == FrameFault::WrongSize) side = f.size / 2, step = 2;
    im.data.resize(static_cast<std::size_t>(side) * static_cast<std::size_t>(side) * 2);
    for (int v = 0; v < side; ++v)
      for (int u = 0; u < side; ++u) {
        const std::uint16_t x = c[static_cast<std::size_t>(step * v * f.size + step * u)];
        const std::size_t i = 2 * static_cast<std::size_t>(v * side + u);
        im.data[i] = static_cast<std::uint8_t>(x & 0xff), im.data[i + 1] = static_cast<std::uint8_t>(x >> 8);
      }
    im.width = im.height = static_cast<std::int16_t>(side);
    fault = fault == FrameFault::Missing ? fault : FrameFault::None;
  }
  switch (fault) {
    case FrameFault::Blank: std::fill(im.data.begin(), im.data.end(), std::uint8_t{0}); break;
    case FrameFault::Saturated:  // over-exposed: sixteen times the gain, clipped
      for (auto& g : im.data) g = static_cast<std::uint8_t>(std::min(255, 16 * g));
      break;
    case FrameFault::WrongSize: {
      // Half the resolution: a camera set to the wrong mode.
      const int h = f.size / 2;
      std::vector<std::uint8_t> small(static_cast<std::size_t>(h) * h);
      for (int v = 0; v < h; ++v)
        for (int u = 0; u < h; ++u) small[static_cast<std::size_t>(v * h + u)] = im.data[static_cast<std::size_t>(2 * v * f.size + 2 * u)];
      im.data = std::move(small);
      im.width = im.height = static_cast<std::int16_t>(h);
      break;
    }
    default: break;
  }
  im.size = static_cast<std::int32_t>(im.data.size());
  std::vector<std::uint8_t> bytes;
  if (fault != FrameFault::Missing) bytes = encode(im);
  if (!bytes.empty()) {
    holdsite::camera_info_t info{};
    info.utime = im.utime;
    info.request_id = im.request_id;
    info.bin = im.bin;
    info.width = im.width;
    info.height = im.height;
    info.pose_fingerprint = cell_.camera_fingerprint(q.bin);
    publish(channel::kCameraInfo, encode(info));
    publish(channel::kCamera[q.bin], bytes);
  }  // missing: nothing, now or on a repeat
  served_.emplace_back(q.request_id, std::move(bytes));
  if (served_.size() > kServedCache) served_.pop_front();
}

bool CellServer::current_done(const sim::RobotStatus& s) const {
  if (command_id_ == 0) return false;
  if (rejected_ || stopped_idle_) return true;
  const sim::ChannelStatus& ch = on_gripper_ ? s.gripper : s.arm;
  return ch.id == sim_id_ && (ch.state == sim::CommandState::Done || ch.state == sim::CommandState::Failed);
}

void CellServer::on_clock(const std::uint8_t* d, std::size_t n) {
  holdsite::clock_t c{};
  if (!decode(d, n, c)) return void(++ignored_);
  if (c.kind != holdsite::clock_t::GRANT) return;  // our own TICKs (multicast loops back)
  if (c.sequence <= last_seq_) {
    ++repeats_;
    if (c.sequence == last_seq_) publish_state(last_seq_);  // the controller missed our TICK
    return;
  }
  if (c.command_id > command_id_ || c.request_id > last_request_) {
    // The GRANT overtook a command or request it depends on: say where we are, so that the
    // controller sends them again, and advance only once they are here.
    ++held_grants_;
    publish_state(last_seq_);
    return;
  }
  journal(channel::kClock, d, n);
  ++grants_;
  // The controller acted on our last TICK, so it had every frame up to the request that TICK
  // carried (the first copy's: repeats carry the same or more).
  confirmed_request_ = tick_request_;
  // Whole steps until the clock reaches until_utime; or the first step that finishes the command.
  const bool was_done = current_done(cell_.status());
  std::int64_t k = 0;
  while (utime() < c.until_utime) {
    cell_.step();
    ++steps_;
    if (done_utime_ < 0 && !was_done && current_done(cell_.status())) {
      done_utime_ = utime();
      if (c.stop_on_event) break;
    }
    if (busy_ && !muted_ && ++k % 100 == 0) busy_();
  }
  last_seq_ = c.sequence;
  tick_request_ = last_request_;
  publish_state(c.sequence);
  if (!muted_ && !checkpoint_path_.empty() && grants_ % checkpoint_every_ == 0) write_checkpoint();
}

void CellServer::on_stats(const std::uint8_t* d, std::size_t n) {
  holdsite::cycle_stats_t s{};
  if (!decode(d, n, s)) return void(++ignored_);
  if (s.finished) done_ = true;
}

void CellServer::publish_state(std::int64_t sequence) {
  if (muted_) return;
  const sim::RobotStatus s = cell_.status();
  holdsite::arm_status_t a{};
  a.utime = utime();
  a.command_id = command_id_;
  a.done = current_done(s);
  if (a.done && done_utime_ < 0) done_utime_ = a.utime;
  a.done_utime = a.done ? done_utime_ : 0;
  a.stop_reason = !a.done ? St::STOP_NONE : rejected_ ? St::STOP_REJECTED : stopped_idle_ ? St::STOP_REACHED : stop_reason((on_gripper_ ? s.gripper : s.arm).reason, on_gripper_);
  a.position[0] = s.x, a.position[1] = s.y, a.position[2] = s.z;
  a.wrist_rad = s.wrist;
  a.gripper_gap = s.gap;
  a.proximity = s.proximity;
  a.grasp = s.grasp;
  a.overload = s.overload;
  a.moving = s.moving;
  // One pass over the parts in the world for the hand, the census and the causes of falls.
  const sim::Cell::Tally tally = cell_.tally();
  const std::vector<int>& held = tally.in_hand;
  a.num_held = static_cast<std::int16_t>(held.size());
  a.held_part_ids.assign(held.begin(), held.end());
  a.sequence = sequence;
  a.reason = rejected_ ? refusal_ : "";
  a.vacuum = s.vacuum;
  a.hand = cell_.hand_name();
  max_held_ = std::max(max_held_, static_cast<int>(held.size()));
  transport_.publish(channel::kArmStatus, a);

  const std::array<int, 6>& census = tally.census;
  const std::array<int, sim::kFallCauses>& by_cause = tally.fallen_by_cause;
  holdsite::cell_truth_t t{};
  t.utime = a.utime;
  t.in_bin[0] = census[static_cast<std::size_t>(sim::Location::BinA)];
  t.in_bin[1] = census[static_cast<std::size_t>(sim::Location::BinB)];
  t.in_hand = census[static_cast<std::size_t>(sim::Location::Hand)];
  t.delivered = census[static_cast<std::size_t>(sim::Location::Site1)] + census[static_cast<std::size_t>(sim::Location::Site2)];
  t.fallen = census[static_cast<std::size_t>(sim::Location::Out)];
  t.parts_total = t.in_bin[0] + t.in_bin[1] + t.in_hand + t.delivered + t.fallen;
  static_assert(sim::kFallCauses == holdsite::cell_truth_t::FALL_CAUSES, "cell_truth_t's FALL_* are sim::FallCause");
  for (int k = 0; k < sim::kFallCauses; ++k) t.fallen_by_cause[k] = by_cause[static_cast<std::size_t>(k)];
  transport_.publish(channel::kTruth, t);

  holdsite::clock_t c{};
  c.utime = a.utime;
  c.kind = holdsite::clock_t::TICK;
  c.sequence = sequence;
  c.step_utime = seconds_to_utime(cell_.config().physics.dt);
  c.command_id = command_id_;
  c.request_id = last_request_;
  transport_.publish(channel::kClock, c);
}

}  // namespace holdsite
