// The cell's state as bytes, for holdsite-sim --checkpoint: what a new process needs to go on
// from the moment it was taken, without replaying the session from its start.
//
// Binary, native byte order (a checkpoint is read back on the machine that wrote it), doubles as
// their own bits so that every pose and velocity comes back exactly:
//   "holdsite-sim-state 3\n", the seed, the hand's name, the part count, the cell's clock and
//   ODE's random state, the robot's bodies (the carriages, the ram, the wrist, then the two
//   fingers or the cup), its servo profiles, command channels and sensors, the vacuum cup's state
//   (a cup only), then every part in creation order (type, bin, reflectance, whether it is still
//   in the world; if so its body, rest window, collision state, conveyor, auto-disable samples; if
//   not, only its census record: site, fall cause and the pose it left with), and
//   "end\n".
// States 1 and 2 (before the hands, or before parts that left were taken out of the world) are
// refused: a checkpoint belongs to the holdsite-sim that is running the session.
//
// Exact: the auto-disable counters are the cell's own (Impl::auto_disable), and contacts are made
// in an order fixed by the world alone (Impl::make_contacts), not by the history of ODE's spaces,
// which no API can read or set. So a restored cell steps as the dead one would have, to the bit
// (tests/sim/test_cell_state.py; the processes test compares whole sessions).
#include <cmath>
#include <cstring>
#include <string>
#include <type_traits>

#include "cell_impl.hpp"
#include "holdsite/error.hpp"

namespace holdsite::sim {

namespace {
constexpr const char* kMagic = "holdsite-sim-state 3\n";
constexpr const char* kEnd = "end\n";

class Writer {
 public:
  template <typename T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const char*>(&v);
    out.append(p, sizeof v);
  }
  void str(const std::string& s) {
    put(static_cast<std::uint32_t>(s.size()));
    out += s;
  }
  void body(dBodyID b) {
    for (const dReal* v : {dBodyGetPosition(b), dBodyGetLinearVel(b), dBodyGetAngularVel(b)})
      for (int k = 0; k < 3; ++k) put(static_cast<double>(v[k]));
    const dReal* q = dBodyGetQuaternion(b);
    for (int k = 0; k < 4; ++k) put(static_cast<double>(q[k]));
    put(static_cast<std::uint8_t>(dBodyIsEnabled(b) != 0));
  }
  template <typename T, std::size_t N>
  void put(const std::array<T, N>& a) {
    for (const T& x : a) put(x);
  }
  void channel(const ChannelStatus& c) {
    put(c.id);
    put(c.state);
    str(c.reason);
  }
  std::string out;
};

// ODE normalises every quaternion it is given, and normalising a unit quaternion again can move
// its last bits; so look for the input whose normalisation is the saved one (the step made the
// saved one by normalising, so there is one close by). False if none was found.

bool set_exactly(dBodyID b, const dQuaternion in, const double (&want)[4]) {
  dBodySetQuaternion(b, in);
  const dReal* got = dBodyGetQuaternion(b);
  return got[0] == want[0] && got[1] == want[1] && got[2] == want[2] && got[3] == want[3];
}

bool set_quaternion(dBodyID b, const double (&want)[4]) {
  dQuaternion in = {want[0], want[1], want[2], want[3]};
  for (int it = 0; it < 8; ++it) {
    if (set_exactly(b, in, want)) return true;
    const dReal* got = dBodyGetQuaternion(b);
    for (int k = 0; k < 4; ++k) in[k] += want[k] - got[k];  // the rounding error, back
  }
  // The wanted one is off unit length by the rounding of the 1/|q| it was made with; inputs
  // scaled by 1 + j 2^-50 round that factor differently, and one of them the same way.
  for (int j = 1; j <= 4096; ++j) {
    const double t = 1.0 + (j % 2 ? 1 : -1) * std::ldexp(static_cast<double>((j + 1) / 2), -50);
    const dQuaternion x = {want[0] * t, want[1] * t, want[2] * t, want[3] * t};
    if (set_exactly(b, x, want)) return true;
  }
  // Last, inputs further off unit length, as the step's own was before it normalised (by about its
  // rotation over the step squared: 1e-7 and more): each scale rounds the products and ODE's factor
  // another way, and one rounds all four back (a body of the vacuum pick turned 1e-3 rad needed it).
  for (int j = 1; j <= 20000; ++j) {
    const double t = 1.0 + (j % 2 ? 1 : -1) * static_cast<double>((j + 1) / 2) * 1.2345678901234e-11;
    const dQuaternion x = {want[0] * t, want[1] * t, want[2] * t, want[3] * t};
    if (set_exactly(b, x, want)) return true;
  }
  dBodySetQuaternion(b, want);
  return false;
}

class Reader {
 public:
  Reader(const std::string& bytes, const std::string& source) : b_(bytes), source_(source) {}
  ConfigError fail(const std::string& why) const { return ConfigError(source_ + ": " + why + " (a checkpoint written by holdsite-sim --checkpoint)"); }
  template <typename T>
  T get() {
    static_assert(std::is_trivially_copyable_v<T>);
    if (at_ + sizeof(T) > b_.size()) throw fail("ends at byte " + std::to_string(b_.size()) + " (cut short?)");
    T v;
    std::memcpy(&v, b_.data() + at_, sizeof v);
    at_ += sizeof v;
    return v;
  }
  template <typename T>
  void get(T& v) {
    v = get<T>();
  }
  template <typename T, std::size_t N>
  void get(std::array<T, N>& a) {
    for (T& x : a) get(x);
  }
  std::string str() {
    const auto n = get<std::uint32_t>();
    if (n > 4096 || at_ + n > b_.size()) throw fail("a damaged text field at byte " + std::to_string(at_));
    std::string s(b_.data() + at_, n);
    at_ += n;
    return s;
  }
  bool literal(const char* s) {
    const std::size_t n = std::strlen(s);
    if (b_.compare(at_, n, s) != 0) return false;
    at_ += n;
    return true;
  }
  void body(dBodyID b) {
    double v[4][3], q[4];
    for (auto& x : v[0]) get(x);
    for (auto& x : v[1]) get(x);
    for (auto& x : v[2]) get(x);
    for (double& x : q) get(x);
    const bool enabled = get<std::uint8_t>() != 0;
    dBodySetPosition(b, v[0][0], v[0][1], v[0][2]);
    if (!set_quaternion(b, q)) ++inexact;
    dBodySetLinearVel(b, v[1][0], v[1][1], v[1][2]);
    dBodySetAngularVel(b, v[2][0], v[2][1], v[2][2]);
    enabled ? dBodyEnable(b) : dBodyDisable(b);
  }
  void channel(ChannelStatus& c) {
    get(c.id);
    get(c.state);
    c.reason = str();
  }
  std::size_t at() const { return at_; }
  int inexact = 0;  // bodies whose orientation came back within an ulp, not to the bit
  std::size_t size() const { return b_.size(); }

 private:
  const std::string& b_;
  std::string source_;
  std::size_t at_ = 0;
};

void profile(Writer& w, const Profile& p) {
  for (double x : {p.s, p.v, p.target, p.vmax, p.amax}) w.put(x);
}
void profile(Reader& r, Profile& p) {
  for (double* x : {&p.s, &p.v, &p.target, &p.vmax, &p.amax}) r.get(*x);
}
}  // namespace

std::string Cell::save_state() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  const Impl& m = *impl_;
  // The parked tool's bodies and the changer's state are not in the format (robot_bodies() is
  // the mounted tool's): a checkpoint would restore a cell with the wrong tool's physics.
  if (m.cfg.tool_changer)
    throw ConfigError("a cell with the tool changer (hand \"both\") cannot be checkpointed: its state format holds one tool "
                      "(run it without --checkpoint, or with one hand)");
  Writer w;
  w.out = kMagic;
  w.put(m.cfg.seed);
  w.str(m.cfg.hand_name);
  w.put(static_cast<std::uint32_t>(m.parts.size()));
  w.put(m.ode_rng);
  w.put(m.loads);
  w.put(m.steps);
  w.put(m.time);
  for (int b = 0; b < 2; ++b) w.put(m.frames[b]), w.put(m.target_height[b]), w.put(m.target_held[b]);
  // The robot.
  for (dBodyID b : m.robot_bodies()) w.body(b);
  for (double x : m.ref) w.put(x);
  w.put(m.ref_w);
  for (double x : m.path_p0) w.put(x);
  for (double x : m.path_u) w.put(x);
  profile(w, m.path);
  profile(w, m.wprof);
  w.put(m.arm_mode);
  for (double x : m.move_target) w.put(x);
  for (double x : {m.arm_settle_timer, m.arm_start_force}) w.put(x);
  w.put(m.guarded_tripped);
  w.put(m.arm_abort_on_overload);
  w.channel(m.arm);
  w.channel(m.grip);
  w.put(m.next_id);
  w.put(m.grip_mode);
  for (double x : {m.grip_target_pos, m.grip_force, m.grip_timer, m.grip_still, m.grip_gap_mark, m.grip_clear, m.grip_hold_gap}) w.put(x);
  w.put(m.stop_requested);
  // Sensors as the last step left them (status() reports them; hand_set() reads `touching`).
  w.put(m.proximity), w.put(m.grasp), w.put(m.overload);
  for (bool t : m.hand_touch) w.put(t);
  w.put(m.hand_force);
  w.put(m.hand_contact);
  w.put(m.any_in_hand);  // the fall history's last step
  w.str(m.overload_detail);
  w.put(static_cast<std::uint32_t>(m.touching.size()));
  for (const auto& t : m.touching) w.put(t);
  if (m.vacuum_hand()) {
    // The cup's body is with the robot's; its bellows' slider follows from the two bodies' poses.
    w.put(m.suction), w.put(m.sealed), w.put(m.vacuum);
    w.put(m.sealed_part);
    w.put(m.seal_gap);
    w.put(m.seal_point);
    w.put(m.suction_on_cup);
  }
  // The parts, in creation order (their ids).
  for (const PartRec& p : m.parts) {
    w.put(p.type);
    w.put(p.loaded_bin);
    w.put(p.reflectance);
    w.put(static_cast<std::uint8_t>(p.body != nullptr));
    if (!p.body) {  // left the world (Impl::retire): what parts() reports of it is all there is
      w.put(p.carried_off);
      w.put(p.fall_cause);
      w.put(p.gone.position), w.put(p.gone.quaternion), w.put(p.gone.mass);
      w.put(p.gone.feature_centre), w.put(p.gone.feature_axis);
      continue;
    }
    w.body(p.body);
    w.put(p.geoms_on);
    w.put(p.carried_off);
    w.put(p.win_pose);
    w.put(p.win_valid), w.put(p.win_robot);
    for (double x : p.aabb) w.put(x);
    w.put(p.adis_samples);
    // Its history since it last rested in a bin: a resumed sim names a later fall's cause as the
    // clean one does.
    w.put(p.hist_descent), w.put(p.hist_hand), w.put(p.hist_held_part);
    w.put(p.hist_in_hand), w.put(p.hist_gripped), w.put(p.hist_on_site);
    w.put(p.left_hand_at);
    w.put(p.fall_cause);
    w.put(p.adis_next), w.put(p.adis_ready), w.put(p.adis_steps_left);
  }
  w.out += kEnd;
  return w.out;
}

int Cell::restore_state(const std::string& bytes, const std::string& source) {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  Impl& m = *impl_;
  Reader r(bytes, source);
  if (!r.literal(kMagic)) throw r.fail("not a holdsite-sim state (expected '" + std::string(kMagic, std::strlen(kMagic) - 1) + "' first)");
  if (!m.parts.empty()) throw ConfigError(source + ": the cell to restore into has loaded parts already");
  if (bytes.size() < std::strlen(kEnd) || bytes.compare(bytes.size() - std::strlen(kEnd), std::string::npos, kEnd) != 0)
    throw r.fail("does not end with 'end' (cut short?)");
  const auto seed = r.get<std::uint64_t>();
  if (seed != m.cfg.seed) throw r.fail("written for --seed " + std::to_string(seed) + ", this cell has --seed " + std::to_string(m.cfg.seed));
  const std::string hand = r.str();
  if (hand != m.cfg.hand_name) throw r.fail("written for --hand " + hand + ", this cell has --hand " + m.cfg.hand_name);
  const auto n_parts = r.get<std::uint32_t>();
  if (n_parts > 100000) throw r.fail(std::to_string(n_parts) + " parts: damaged");
  r.get(m.ode_rng);
  r.get(m.loads);
  r.get(m.steps);
  r.get(m.time);
  for (int b = 0; b < 2; ++b) r.get(m.frames[b]), r.get(m.target_height[b]), r.get(m.target_held[b]);
  for (dBodyID b : m.robot_bodies()) r.body(b);
  for (double& x : m.ref) r.get(x);
  r.get(m.ref_w);
  for (double& x : m.path_p0) r.get(x);
  for (double& x : m.path_u) r.get(x);
  profile(r, m.path);
  profile(r, m.wprof);
  r.get(m.arm_mode);
  for (double& x : m.move_target) r.get(x);
  r.get(m.arm_settle_timer), r.get(m.arm_start_force);
  r.get(m.guarded_tripped);
  r.get(m.arm_abort_on_overload);
  r.channel(m.arm);
  r.channel(m.grip);
  r.get(m.next_id);
  r.get(m.grip_mode);
  for (double* x : {&m.grip_target_pos, &m.grip_force, &m.grip_timer, &m.grip_still, &m.grip_gap_mark, &m.grip_clear, &m.grip_hold_gap}) r.get(*x);
  r.get(m.stop_requested);
  r.get(m.proximity), r.get(m.grasp), r.get(m.overload);
  for (bool& t : m.hand_touch) r.get(t);
  r.get(m.hand_force);
  r.get(m.hand_contact);
  r.get(m.any_in_hand);
  m.overload_detail = r.str();
  const auto n_touch = r.get<std::uint32_t>();
  if (n_touch > 1000000) throw r.fail(std::to_string(n_touch) + " contacts: damaged");
  m.touching.resize(n_touch);
  for (auto& t : m.touching) r.get(t);
  if (m.vacuum_hand()) {
    r.get(m.suction), r.get(m.sealed), r.get(m.vacuum);
    r.get(m.sealed_part);
    if (m.sealed_part < -1 || m.sealed_part >= static_cast<int>(n_parts) || m.sealed != (m.sealed_part >= 0))
      throw r.fail("the cup's sealed part " + std::to_string(m.sealed_part) + ": damaged");
    r.get(m.seal_gap);
    r.get(m.seal_point);
    r.get(m.suction_on_cup);
  }
  for (std::uint32_t i = 0; i < n_parts; ++i) {
    const auto type = r.get<PartType>();
    if (type != PartType::ConnectingRod && type != PartType::Yoke && type != PartType::Cylinder)
      throw r.fail("part " + std::to_string(i) + " has an unknown type: damaged");
    const int bin = r.get<int>();
    const double refl = r.get<double>();
    if (r.get<std::uint8_t>() == 0) {
      // Out of the world: a record and no body or geoms, as Impl::retire left it (the geoms of the
      // parts after it are numbered as they are there).
      PartRec gone;
      gone.type = type, gone.loaded_bin = bin, gone.reflectance = refl;
      gone.geoms_on = false;
      gone.first_geom = -1;
      r.get(gone.carried_off);
      r.get(gone.fall_cause);
      r.get(gone.gone.position), r.get(gone.gone.quaternion), r.get(gone.gone.mass);
      r.get(gone.gone.feature_centre), r.get(gone.gone.feature_axis);
      if (gone.carried_off < -1 || gone.carried_off > 1 || gone.fall_cause < -1 || gone.fall_cause >= kFallCauses)
        throw r.fail("part " + std::to_string(i) + ": damaged");
      m.parts.push_back(gone);
      m.count_gone(m.parts.back());
      continue;
    }
    // The same constructor as a load: bodies created in the same order, geoms in the same spaces.
    const int id = m.make_part(type, bin, refl);
    PartRec& p = m.parts[static_cast<std::size_t>(id)];
    r.body(p.body);
    r.get(p.geoms_on);
    r.get(p.carried_off);
    r.get(p.win_pose);
    r.get(p.win_valid), r.get(p.win_robot);
    for (double& x : p.aabb) r.get(x);
    r.get(p.adis_samples);
    r.get(p.hist_descent), r.get(p.hist_hand), r.get(p.hist_held_part);
    r.get(p.hist_in_hand), r.get(p.hist_gripped), r.get(p.hist_on_site);
    r.get(p.left_hand_at);
    r.get(p.fall_cause);
    r.get(p.adis_next), r.get(p.adis_ready), r.get(p.adis_steps_left);
    if (p.adis_next < 0 || p.adis_next >= static_cast<int>(p.adis_samples.size())) throw r.fail("part " + std::to_string(i) + ": damaged");
    m.set_geoms(p, p.geoms_on);
  }
  if (!r.literal(kEnd) || r.at() != r.size()) throw r.fail("has " + std::to_string(r.size() - r.at()) + " bytes more than its parts: damaged");
  return r.inexact;
}

}  // namespace holdsite::sim
