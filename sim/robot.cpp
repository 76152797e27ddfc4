// The Cartesian robot and its parallel-jaw hand: slides and wrist driven by ODE joint motors that
// follow online trajectories (speed and acceleration limited, force limited), the three sensors
// of the original hand, and the command channels (arm, gripper).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "cell_impl.hpp"
#include "holdsite/units.hpp"

namespace holdsite::sim {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmt(const char* f, double a, double b = 0, double c = 0, double d = 0) {
  char buf[200];
  std::snprintf(buf, sizeof buf, f, a, b, c, d);
  return buf;
}

void set_motor(dJointID j, bool slider, double vel, double fmax) {
  if (slider) {
    dJointSetSliderParam(j, dParamVel, vel);
    dJointSetSliderParam(j, dParamFMax, fmax);
  } else {
    dJointSetHingeParam(j, dParamVel, vel);
    dJointSetHingeParam(j, dParamFMax, fmax);
  }
}
}  // namespace

void Profile::step(double dt) {
  const double e = target - s;
  if (e == 0.0 && v == 0.0) return;
  const double vdes = (e > 0 ? 1.0 : -1.0) * std::min(vmax, std::sqrt(2.0 * amax * std::abs(e)));
  const double dv = std::clamp(vdes - v, -amax * dt, amax * dt);
  v += dv;
  s += v * dt;
  // Arrive exactly instead of dithering around the target at the last sub-millimetre.
  if ((target - s) * e <= 0.0 && std::abs(v) <= 2.0 * amax * dt) {
    s = target;
    v = 0.0;
  }
}

namespace {
dBodyID make_body(dWorldID world, double mass, double lx, double ly, double lz, double x, double y, double z) {
  dBodyID b = dBodyCreate(world);
  dMass m;
  dMassSetBoxTotal(&m, mass, lx, ly, lz);
  dBodySetMass(b, &m);
  dBodySetPosition(b, x, y, z);
  dBodySetAutoDisableFlag(b, 0);
  return b;
}

dJointID make_slider(dWorldID world, dBodyID a, dBodyID b, double ax, double ay, double az, double lo, double hi) {
  dJointID j = dJointCreateSlider(world, nullptr);
  dJointAttach(j, a, b);
  dJointSetSliderAxis(j, ax, ay, az);
  dJointSetSliderParam(j, dParamLoStop, lo);
  dJointSetSliderParam(j, dParamHiStop, hi);
  return j;
}
}  // namespace

void Cell::Impl::build_fingers(const HandGeometry& h) {
  const double hx = home[0], hy = home[1], hz = home[2];
  const double g0 = h.max_opening, t = h.finger_thickness;
  const auto geom = [&](dBodyID b, int hand_part) {
    dGeomID g = dCreateBox(dyn, t, h.finger_width, h.finger_length);
    dGeomSetBody(g, b);
    GeomRec r;
    r.id = g;
    r.shape = Shape::Box;
    r.a = t / 2, r.b = h.finger_width / 2, r.c = h.finger_length / 2;
    r.owner = kRobot;
    r.reflectance = 0.45;
    r.mu = h.finger_mu;
    r.hand_part = hand_part;
    geoms.push_back(r);
    dGeomSetData(g, reinterpret_cast<void*>(static_cast<std::intptr_t>(geoms.size())));
  };
  f1 = make_body(world, 0.1, t, h.finger_width, h.finger_length, hx + g0 / 2 + t / 2, hy, hz + h.finger_length / 2);
  f2 = make_body(world, 0.1, t, h.finger_width, h.finger_length, hx - g0 / 2 - t / 2, hy, hz + h.finger_length / 2);
  geom(f1, 1);
  geom(f2, 2);
}

void Cell::Impl::attach_tool(int t) {
  // The wrist's own axes: a tool mounted with the wrist turned has its sliders turned with it.
  const dReal* R = dBodyGetRotation(wrist);
  const double ux = R[0], uy = R[4], uz = R[8];  // the wrist's local +x in the world
  if (t == 1) {
    // The bellows: the lip rides up into it by at most its stroke (the slider's position is the
    // compression); a spring (control()) pushes it back down to its stop.
    jcup = make_slider(world, cup, wrist, 0, 0, -1, -tools[1].bellows_stroke, 0);
  } else {
    const double g0 = tools[0].max_opening;
    jf1 = make_slider(world, f1, wrist, ux, uy, uz, -g0 / 2, 0);
    jf2 = make_slider(world, f2, wrist, -ux, -uy, -uz, -g0 / 2, 0);
  }
}

void Cell::Impl::build_robot() {
  const HandGeometry& h = cfg.hand;
  const double hx = home[0], hy = home[1], hz = home[2];
  const double palm_l = h.palm_length, palm_w = h.palm_width;
  xcar = make_body(world, 8.0, 0.2, 0.2, 0.2, hx, hy, 0.95);
  ycar = make_body(world, 5.0, 0.2, 0.2, 0.2, hx, hy, 0.85);
  zram = make_body(world, 3.0, 0.04, 0.04, 0.4, hx, hy, hz + h.finger_length + palm_h + 0.2);
  wrist = make_body(world, 1.0, palm_l, palm_w, palm_h, hx, hy, hz + h.finger_length + palm_h / 2);
  {
    dGeomID g = dCreateBox(dyn, palm_l, palm_w, palm_h);
    dGeomSetBody(g, wrist);
    GeomRec r;
    r.id = g;
    r.shape = Shape::Box;
    r.a = palm_l / 2, r.b = palm_w / 2, r.c = palm_h / 2;
    r.owner = kRobot;
    r.reflectance = 0.45;
    r.mu = h.finger_mu;
    r.hand_part = 0;
    geoms.push_back(r);
    dGeomSetData(g, reinterpret_cast<void*>(static_cast<std::intptr_t>(geoms.size())));
  }
  hand_label = cfg.hand_name;
  if (cfg.tool_changer) {
    // Both tools, each from its model; the jaws mounted, the cup in its nest.
    for (int t = 0; t < 2; ++t) {
      CellConfig c;
      c.use_hand(models::kChangerTools[t]->name);
      tools[t] = c.hand;
      tools[t].finger_mu = cfg.hand.finger_mu;
      tool_limits[t] = {c.limits.finger_speed, c.limits.grip_force_max, c.limits.grip_force_default};
    }
    tools[0] = cfg.hand;  // the mounted one as configured (overrides of hand.* apply to the jaws)
    tool_limits[0] = {cfg.limits.finger_speed, cfg.limits.grip_force_max, cfg.limits.grip_force_default};
    for (int t = 0; t < 2; ++t) {
      const std::size_t first = geoms.size();
      if (t == 1) build_cup(tools[1]);
      else build_fingers(tools[0]);
      for (std::size_t i = first; i < geoms.size(); ++i) tool_geoms[t].push_back(static_cast<int>(i));
    }
  } else {
    tools[0] = tools[1] = h;  // attach_tool() reads the tool's own geometry
    if (vacuum_hand()) build_cup(h);
    else build_fingers(h);
  }

  const Envelope& e = cfg.envelope;
  // Mechanical stops 2 cm beyond the envelope: the envelope refuses, the stops only catch.
  jx = make_slider(world, xcar, nullptr, 1, 0, 0, e.lo[0] - hx - 0.02, e.hi[0] - hx + 0.02);
  jy = make_slider(world, ycar, xcar, 0, 1, 0, e.lo[1] - hy - 0.02, e.hi[1] - hy + 0.02);
  jz = make_slider(world, zram, ycar, 0, 0, 1, e.lo[2] - hz - 0.02, e.hi[2] - hz + 0.02);
  jw = dJointCreateHinge(world, nullptr);
  dJointAttach(jw, wrist, zram);
  const dReal* wp = dBodyGetPosition(wrist);
  dJointSetHingeAnchor(jw, wp[0], wp[1], wp[2]);
  dJointSetHingeAxis(jw, 0, 0, 1);
  dJointSetHingeParam(jw, dParamLoStop, std::max(-3.14159, e.wrist_lo - 0.01));
  dJointSetHingeParam(jw, dParamHiStop, std::min(3.14159, e.wrist_hi + 0.01));
  if (cfg.tool_changer) {
    tools[1].finger_mu = tools[0].finger_mu;
    attach_tool(0);
    mounted = 0;
    park_tool(1);
    hand_label = std::string(models::kBothHands) + "/" + models::kChangerTools[0]->name;
  } else {
    attach_tool(vacuum_hand() ? 1 : 0);
  }
  ref = home;
  ref_w = 0;
  grip_mode = GripMode::Open;
  grip_target_pos = 0;
}

void Cell::Impl::park_tool(int t) {
  // Into its nest: off the wrist, out of the physics (no joint, body and geoms disabled).
  if (t == 1) {
    if (jcup) dJointDestroy(jcup), jcup = nullptr;
  } else {
    if (jf1) dJointDestroy(jf1), jf1 = nullptr;
    if (jf2) dJointDestroy(jf2), jf2 = nullptr;
  }
  for (dBodyID b : t == 1 ? std::vector<dBodyID>{cup} : std::vector<dBodyID>{f1, f2}) {
    dBodySetLinearVel(b, 0, 0, 0);
    dBodySetAngularVel(b, 0, 0, 0);
    dBodyDisable(b);
  }
  for (const int i : tool_geoms[t]) {
    GeomRec& g = geoms[static_cast<std::size_t>(i)];
    dGeomDisable(g.id);
    g.owner = kParked;
  }
}

void Cell::Impl::mount_tool(int t) {
  // Out of its nest onto the wrist, at rest in the wrist's frame: the fingers fully open, the
  // bellows relaxed (where each was built relative to the palm).
  const dReal* wp = dBodyGetPosition(wrist);
  const dReal* R = dBodyGetRotation(wrist);
  const dReal* wv = dBodyGetLinearVel(wrist);
  const HandGeometry& h = tools[t];
  const double dz = -(h.finger_length / 2 + palm_h / 2);
  const auto place = [&](dBodyID b, double lx) {
    dBodySetPosition(b, wp[0] + R[0] * lx + R[2] * dz, wp[1] + R[4] * lx + R[6] * dz, wp[2] + R[8] * lx + R[10] * dz);
    dBodySetRotation(b, R);
    dBodySetLinearVel(b, wv[0], wv[1], wv[2]);
    dBodySetAngularVel(b, 0, 0, 0);
    dBodyEnable(b);
  };
  if (t == 1) {
    place(cup, 0.0);
  } else {
    const double x = h.max_opening / 2 + h.finger_thickness / 2;
    place(f1, x);
    place(f2, -x);
  }
  for (const int i : tool_geoms[t]) {
    GeomRec& g = geoms[static_cast<std::size_t>(i)];
    dGeomEnable(g.id);
    g.owner = kRobot;
  }
  cfg.hand = tools[t];
  cfg.limits.finger_speed = tool_limits[t][0];
  cfg.limits.grip_force_max = tool_limits[t][1];
  cfg.limits.grip_force_default = tool_limits[t][2];
  attach_tool(t);
  mounted = t;
  grip_mode = GripMode::Open;
  grip_target_pos = 0;
  suction = sealed = vacuum = grasp = false;
  sealed_part = -1;
  hand_label = std::string(models::kBothHands) + "/" + models::kChangerTools[t]->name;
}

std::array<double, 4> Cell::Impl::encoders() const {
  return {home[0] + dJointGetSliderPosition(jx), home[1] + dJointGetSliderPosition(jy),
          home[2] + dJointGetSliderPosition(jz), dJointGetHingeAngle(jw)};
}

double Cell::Impl::gap() const {
  if (vacuum_hand()) return 0.0;  // no jaws
  return cfg.hand.max_opening + dJointGetSliderPosition(jf1) + dJointGetSliderPosition(jf2);
}

bool Cell::Impl::in_envelope(const std::array<double, 3>& p, std::string& why) const {
  const char* names = "xyz";
  for (int i = 0; i < 3; ++i)
    if (p[static_cast<std::size_t>(i)] < cfg.envelope.lo[static_cast<std::size_t>(i)] ||
        p[static_cast<std::size_t>(i)] > cfg.envelope.hi[static_cast<std::size_t>(i)]) {
      why = std::string(1, names[i]) + fmt(" = %.4f m is outside the envelope [%.3f, %.3f]", p[static_cast<std::size_t>(i)],
                                           cfg.envelope.lo[static_cast<std::size_t>(i)], cfg.envelope.hi[static_cast<std::size_t>(i)]);
      return false;
    }
  return true;
}

double Cell::Impl::ray_cast(const double o[3], const double d[3], double tmax) const {
  int owner;
  return ray_cast_owner(o, d, tmax, owner);
}

void Cell::Impl::begin_path(const std::array<double, 3>& to, double vmax, double amax_scale) {
  path_p0 = ref;
  double L = 0;
  for (int i = 0; i < 3; ++i) L += (to[static_cast<std::size_t>(i)] - ref[static_cast<std::size_t>(i)]) * (to[static_cast<std::size_t>(i)] - ref[static_cast<std::size_t>(i)]);
  L = std::sqrt(L);
  double v = vmax, a = kInf;
  for (int i = 0; i < 3; ++i) {
    const auto k = static_cast<std::size_t>(i);
    path_u[k] = L > 0 ? (to[k] - ref[k]) / L : 0.0;
    // The straight line is as fast as its most limited axis allows.
    if (std::abs(path_u[k]) > 1e-12) {
      v = std::min(v, cfg.limits.vmax[k] / std::abs(path_u[k]));
      a = std::min(a, cfg.limits.amax[k] / std::abs(path_u[k]));
    }
  }
  path.s = 0;
  path.v = 0;
  path.target = L;
  path.vmax = v;
  path.amax = std::isfinite(a) ? a * amax_scale : cfg.limits.amax[0];
}

void Cell::Impl::control() {
  const std::array<double, 4> enc = encoders();
  const RobotLimits& L = cfg.limits;
  const double dt = cfg.physics.dt;
  std::array<double, 3> vref{0, 0, 0};
  double wv = 0;
  if (arm_mode != ArmMode::Hold) {
    path.step(dt);
    wprof.step(dt);
    for (std::size_t k = 0; k < 3; ++k) {
      ref[k] = path_p0[k] + path.s * path_u[k];
      vref[k] = path.v * path_u[k];
    }
    ref_w = wprof.s;
    wv = wprof.v;
  }
  const dJointID axes[3] = {jx, jy, jz};
  for (std::size_t k = 0; k < 3; ++k)
    set_motor(axes[k], true, vref[k] + L.position_gain * (ref[k] - enc[k]), L.fmax[k]);
  set_motor(jw, false, wv + L.position_gain * (ref_w - enc[3]), L.wrist_tmax);

  if (vacuum_hand()) {
    if (sealed) {
      // Under vacuum the bellows collapses onto its stop (the cup's lift stroke), drawing the
      // part up, as fast as the ejector empties it (assumed: 50 mm/s); then the part rides on
      // the ram as on rigid jaws.
      set_motor(jcup, true, -0.05, cfg.hand.vacuum_kpa * 1e3 * kPi * cfg.hand.effective_diameter * cfg.hand.effective_diameter / 4);
    } else {
      // The bellows' spring (assumed: 1 N preload, 200 N/m, damped): pressed on a part by the
      // ram's guarded descent, it gives a few newtons, well under the overload limit.
      set_motor(jcup, true, 0.0, 0.0);
      const double x = -dJointGetSliderPosition(jcup), v = -dJointGetSliderPositionRate(jcup);
      dJointAddSliderForce(jcup, 1.0 + 200.0 * x + 2.0 * v);
    }
    return;
  }
  const double p1 = dJointGetSliderPosition(jf1), p2 = dJointGetSliderPosition(jf2);
  if (grip_mode == GripMode::Open) {
    const double v1 = std::clamp(L.position_gain * (grip_target_pos - p1), -L.finger_speed, L.finger_speed);
    const double v2 = std::clamp(L.position_gain * (grip_target_pos - p2), -L.finger_speed, L.finger_speed);
    set_motor(jf1, true, v1, L.finger_fmax_open);
    set_motor(jf2, true, v2, L.finger_fmax_open);
  } else {
    // The jaws are coupled like a rack and pinion: both close at one speed about the hand's axis.
    const double c = (p1 - p2) / 2;
    set_motor(jf1, true, -L.finger_speed - L.position_gain * c, grip_force);
    set_motor(jf2, true, -L.finger_speed + L.position_gain * c, grip_force);
  }
}

void Cell::Impl::sense() {
  const HandGeometry& h = cfg.hand;
  // Proximity: a beam from the middle of the palm's underside along the hand's axis.
  const dReal* wp = dBodyGetPosition(wrist);
  const double o[3] = {wp[0], wp[1], wp[2] - palm_h / 2 - 1e-6};
  const double down[3] = {0, 0, -1};
  proximity = ray_cast(o, down, h.proximity_range) < h.proximity_range;
  overload = hand_force > cfg.limits.overload_force;
  sense_arm();
  if (tool_target >= 0 && grip.state == CommandState::Running) {
    // A tool change: the tool plate unlocked, the tool into its nest, the other's plate locked.
    // The swap itself happens at the end (the arm holds still at the stand meanwhile).
    tool_timer += cfg.physics.dt;
    if (tool_timer >= models::kToolChangeSeconds - 1e-9) {
      park_tool(mounted);
      mount_tool(tool_target);
      tool_target = -1;
      ++tool_changes;
      grip.state = CommandState::Done;
      grip.reason = "changed";
    }
  }
  if (vacuum_hand()) {
    sense_cup();
  } else {
    sense_jaws();
  }
}

void Cell::Impl::sense_jaws() {
  const HandGeometry& h = cfg.hand;
  const double dt = cfg.physics.dt;
  // Grasp: a light beam across the jaws just above the fingertips (the hand stays vertical: the
  // wrist turns about z only).
  const dReal* a = dBodyGetPosition(f1);
  const dReal* b = dBodyGetPosition(f2);
  // The beam runs between the fingers' mid-planes: a gripped part sinks a little into the pads
  // (the contact surface layer), and a beam starting inside it would not see it.
  const double zb = -h.finger_length / 2 + h.grasp_beam_height;
  double s[3], e[3], d[3];
  for (int k = 0; k < 3; ++k) {
    s[k] = b[k] + (k == 2 ? zb : 0);
    e[k] = a[k] + (k == 2 ? zb : 0);
    d[k] = e[k] - s[k];
  }
  const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  grasp = false;
  if (len > 1e-4) {
    for (double& x : d) x /= len;
    grasp = ray_cast(s, d, len) < len;
  }
  // A part that was held and is no longer between the jaws has slipped (or been knocked out):
  // the closed command's outcome changes, so the controller sees why a lifted grasp failed.
  // The beam alone can blink while a part shifts in the pads; a part that has left also lets the
  // jaws close further, by more than 2 mm.
  if (grip_mode == GripMode::Close && grip.state == CommandState::Done && grip.reason == "holding") {
    grip_clear = grasp ? 0 : grip_clear + dt;
    if (grip_clear >= 0.02 && gap() < grip_hold_gap - 0.002) grip.reason = "slipped";
  }
  if (grip.state == CommandState::Running && tool_target < 0) {
    grip_timer += dt;
    grip_clear = 0;
    const double p1 = dJointGetSliderPosition(jf1), p2 = dJointGetSliderPosition(jf2);
    if (grip_mode == GripMode::Open) {
      if (std::abs(p1 - grip_target_pos) < 3e-4 && std::abs(p2 - grip_target_pos) < 3e-4) {
        grip.state = CommandState::Done;
        grip.reason = "opened";
      } else if (grip_timer > 2.0) {
        grip.state = CommandState::Failed;
        grip.reason = "blocked";
      }
    } else {
      // Closed when the gap has not changed by 0.1 mm in 50 ms (the pads stall on the part or on
      // each other); the rates alone dither with the contact solver.
      const double g = gap();
      if (grip_still <= 0 || std::abs(g - grip_gap_mark) > 1e-4) {
        grip_gap_mark = g;
        grip_still = dt;
      } else {
        grip_still += dt;
      }
      if (g < 5e-4 || (grip_still >= 0.05 && grip_timer >= 0.05)) {
        grip.state = CommandState::Done;
        grip.reason = grasp ? "holding" : "closed_empty";
        grip_hold_gap = g;
      }
    }
  }
}

void Cell::Impl::sense_arm() {
  const double dt = cfg.physics.dt;
  const std::array<double, 4> enc = encoders();
  if (arm.state == CommandState::Running) {
    const auto hold_here = [&] {
      for (std::size_t k = 0; k < 3; ++k) ref[k] = enc[k];
      ref_w = enc[3];
      path.v = 0;
      wprof.v = 0;
      arm_mode = ArmMode::Hold;
    };
    // An overload aborts a motion that runs into something: the force must exceed the limit and
    // have grown since the command began, so that the retreat from a collision that has just
    // been aborted (still pressing, force above the limit) is possible.
    if (arm_abort_on_overload && overload && hand_force > arm_start_force + 0.25 * cfg.limits.overload_force) {
      // A breakaway: hold where the hand is, so the motors stop pushing into what it hit.
      hold_here();
      arm.state = CommandState::Failed;
      arm.reason = "overload";
      overload_detail = fmt("%.0f N net on the hand, hardest contact with ", hand_force) + owner_name(hand_contact);
      stop_requested = false;
    } else if (stop_requested) {
      if (path.at_target() && wprof.at_target()) {
        arm_mode = ArmMode::Hold;
        arm.state = CommandState::Done;
        arm.reason = "stopped";
        stop_requested = false;
      }
    } else if (arm_mode == ArmMode::Guarded) {
      if (!guarded_tripped && proximity) {
        guarded_tripped = true;
        path.stop_soon();
      }
      if (path.at_target()) {
        arm_mode = ArmMode::Hold;
        arm.state = guarded_tripped ? CommandState::Done : CommandState::Failed;
        arm.reason = guarded_tripped ? "proximity" : "depth_limit";
      }
    } else if (arm_mode == ArmMode::Move) {
      if (path.at_target() && wprof.at_target()) {
        double err = 0;
        for (std::size_t k = 0; k < 3; ++k) err = std::max(err, std::abs(enc[k] - move_target[k]));
        if (err < 0.001 && std::abs(enc[3] - move_target[3]) < 0.005) {
          arm_mode = ArmMode::Hold;
          arm.state = CommandState::Done;
          arm.reason = "reached";
        } else if ((arm_settle_timer += dt) > 1.5) {
          hold_here();
          arm.state = CommandState::Failed;
          arm.reason = "blocked";
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The vacuum cup

void Cell::Impl::build_cup(const HandGeometry& h) {
  const double L = h.finger_length, r = h.max_opening / 2, lip_h = 0.008, bellows_r = 0.75 * r;
  cup = dBodyCreate(world);
  dMass m;
  dMassSetCylinderTotal(&m, 0.03, 3, r, L);
  dBodySetMass(cup, &m);
  dBodySetPosition(cup, home[0], home[1], home[2] + L / 2);
  dBodySetAutoDisableFlag(cup, 0);
  // The lip touches on its ring: twelve beads whose undersides are the lip's plane (the TCP when
  // relaxed), so that a part held on the lip pivots about its edge (ODE's cylinder-cylinder
  // contact would give one point in the middle). Above them the cup's disc, 1 mm higher, and the
  // bellows up to the palm.
  const auto add = [&](dGeomID g, Shape shape, double a, double b, double dx, double dy, double dz) {
    dGeomSetBody(g, cup);
    dGeomSetOffsetPosition(g, dx, dy, dz);
    GeomRec rec;
    rec.id = g;
    rec.shape = shape;
    rec.a = a, rec.b = b;
    rec.owner = kRobot;
    rec.reflectance = 0.30;  // dark rubber
    rec.mu = h.finger_mu;
    rec.hand_part = 0;       // the cup is the hand's face: its contacts are the palm's
    geoms.push_back(rec);
    dGeomSetData(g, reinterpret_cast<void*>(static_cast<std::intptr_t>(geoms.size())));
  };
  const double bead = 0.0025;
  for (int i = 0; i < 12; ++i) {
    const double a = i * kPi / 6;
    add(dCreateSphere(dyn, bead), Shape::Sphere, bead, 0, (r - bead) * std::cos(a), (r - bead) * std::sin(a), -L / 2 + bead);
  }
  add(dCreateCylinder(dyn, r, lip_h), Shape::Cylinder, r, lip_h / 2, 0, 0, -L / 2 + 0.001 + lip_h / 2);
  add(dCreateCylinder(dyn, bellows_r, L - lip_h - 0.001), Shape::Cylinder, bellows_r, (L - lip_h - 0.001) / 2, 0, 0, (lip_h + 0.001) / 2);
}

double Cell::Impl::ray_cast_owner(const double o[3], const double d[3], double tmax, int& owner) const {
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::min(o[k], o[k] + d[k] * tmax);
    hi[k] = std::max(o[k], o[k] + d[k] * tmax);
  }
  double best = kInf;
  owner = kCellFloor;
  for (const GeomRec& g : geoms) {
    // Parts the conveyors took have left the world with their geoms (Impl::retire), so this loop
    // costs the same after many loads as after one.
    if (g.owner == kRobot || g.owner == kParked) continue;
    dReal aabb[6];
    dGeomGetAABB(g.id, aabb);
    if (aabb[1] < lo[0] || aabb[0] > hi[0] || aabb[3] < lo[1] || aabb[2] > hi[1] || aabb[5] < lo[2] || aabb[4] > hi[2]) continue;
    double t, n[3];
    if (intersect(prim_of(g), o, d, std::min(best, tmax), t, n)) best = t, owner = g.owner;
  }
  return best;
}

// Rays straight down (the hand stays vertical) from 1 cm above the lip's plane, over the lip's
// ring, a ring at half its radius and its centre, as far as a surface the bellows could still
// tilt to and the lip still follow.
bool Cell::Impl::cup_rays(std::array<double, kCupRays>& gap_out, std::array<int, kCupRays>& owner, std::array<double, 3>& centre_hit) const {
  const HandGeometry& h = cfg.hand;
  const double r = h.max_opening / 2, above = 0.01;
  const double reach = h.lip_compliance + r * std::tan(h.bellows_tilt_deg * kPi / 180) + 0.002;
  const dReal* c = dBodyGetPosition(cup);
  const double lip[3] = {c[0], c[1], c[2] - h.finger_length / 2};
  const double down[3] = {0, 0, -1};
  bool all = true;
  for (int i = 0; i < kCupRays; ++i) {
    double dx = 0, dy = 0;
    if (i < 16) dx = r * std::cos(i * kPi / 8), dy = r * std::sin(i * kPi / 8);
    else if (i < 24) dx = r / 2 * std::cos((i - 16) * kPi / 4), dy = r / 2 * std::sin((i - 16) * kPi / 4);
    const double o[3] = {lip[0] + dx, lip[1] + dy, lip[2] + above};
    int who = kCellFloor;
    const double t = ray_cast_owner(o, down, above + reach, who);
    const auto k = static_cast<std::size_t>(i);
    gap_out[k] = t - above;
    owner[k] = std::isfinite(t) && who >= 0 ? who : -1;
    all &= owner[k] >= 0;
    if (i == kCupRays - 1 && std::isfinite(t)) centre_hit = {o[0], o[1], o[2] - t};
  }
  return all;
}

bool Cell::Impl::seal_test(int& part, std::array<double, kCupRays>& gap_out, std::array<double, 3>& centre_hit, std::string* why) const {
  const HandGeometry& h = cfg.hand;
  std::array<int, kCupRays> owner{};
  const bool all = cup_rays(gap_out, owner, centre_hit);
  const auto no = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  // A hole (the big end's ring), an edge (a shaft narrower than the lip) or another part under
  // the lip lets the air in.
  if (!all) return no("a hole or an edge under the lip");
  part = owner[0];
  for (int o : owner)
    if (o != part) return no("two parts under the lip");
  // Least-squares plane z = a x + b y + c over the rays: the samples are symmetric about the
  // centre, so the normal equations decouple.
  const double r = h.max_opening / 2;
  double sxz = 0, syz = 0, sxx = 0, syy = 0, sz = 0;
  std::array<double, kCupRays> x{}, y{};
  for (int i = 0; i < kCupRays; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (i < 16) x[k] = r * std::cos(i * kPi / 8), y[k] = r * std::sin(i * kPi / 8);
    else if (i < 24) x[k] = r / 2 * std::cos((i - 16) * kPi / 4), y[k] = r / 2 * std::sin((i - 16) * kPi / 4);
    const double z = -gap_out[k];
    sxz += x[k] * z, syz += y[k] * z, sxx += x[k] * x[k], syy += y[k] * y[k], sz += z;
  }
  const double a = sxz / sxx, b = syz / syy, c = sz / kCupRays;
  double lo = HUGE_VAL, hi = -HUGE_VAL, touch = HUGE_VAL;
  for (std::size_t k = 0; k < static_cast<std::size_t>(kCupRays); ++k) {
    const double res = -gap_out[k] - (a * x[k] + b * y[k] + c);
    lo = std::min(lo, res), hi = std::max(hi, res), touch = std::min(touch, gap_out[k]);
  }
  if (std::atan(std::sqrt(a * a + b * b)) > h.bellows_tilt_deg * kPi / 180) return no("the surface faces away beyond the bellows' tilt");
  if (hi - lo > h.lip_compliance) return no(fmt("the surface under the lip deviates %.1f mm from a plane", (hi - lo) * 1e3));
  if (touch > 0.001) return no("the lip does not touch the surface");
  return true;
}

void Cell::Impl::sense_cup() {
  const double dt = cfg.physics.dt;
  if (suction && !sealed) {
    int part = -1;
    std::array<double, 3> at{};
    if (seal_test(part, seal_gap, at)) sealed = true, sealed_part = part, seal_point = at;
  } else if (sealed) {
    // Sealed: the lip keeps the shape it sealed on; it leaks where it is pulled off the surface
    // by more than it can stretch (a pull beyond Δp·A, a peel about the lip's edge), or when
    // anything but that part comes under it.
    std::array<double, kCupRays> gap_now{};
    std::array<int, kCupRays> owner{};
    std::array<double, 3> at = seal_point;
    cup_rays(gap_now, owner, at);
    bool holds = true;
    for (std::size_t k = 0; k < static_cast<std::size_t>(kCupRays) && holds; ++k)
      holds = owner[k] == sealed_part && gap_now[k] - seal_gap[k] <= cfg.hand.lip_stretch;
    if (holds) seal_point = at;
    else sealed = false, sealed_part = -1;
  }
  grasp = false;
  vacuum = sealed;
  if (grip_mode == GripMode::Close && grip.state == CommandState::Done && grip.reason == "holding" && !sealed) grip.reason = "slipped";
  if (grip.state == CommandState::Running && tool_target < 0) {
    grip_timer += dt;
    if (grip_mode == GripMode::Open) {
      // The valve vents the cup (assumed: 50 ms until the part is free).
      if (grip_timer >= 0.05) grip.state = CommandState::Done, grip.reason = "opened";
    } else if (sealed) {
      grip.state = CommandState::Done, grip.reason = "holding";
    } else if (grip_timer >= 0.3) {
      // Nothing sealed in 0.3 s (assumed: a 30 mm cup evacuates in well under that): the suction
      // stays on, and a seal made later still holds.
      grip.state = CommandState::Done, grip.reason = "closed_empty";
    }
  }
}

// While sealed, Δp·A pulls the part at the seal towards the cup and the cup towards the part;
// contacts at the lip carry the rest. No joint: what holds the part is that force alone.
void Cell::Impl::apply_suction() {
  suction_on_cup = {0, 0, 0};
  if (!sealed || sealed_part < 0) return;
  PartRec& p = parts[static_cast<std::size_t>(sealed_part)];
  if (p.carried_off >= 0) return;
  const double r = cfg.hand.effective_diameter / 2;
  const double F = cfg.hand.vacuum_kpa * 1e3 * kPi * r * r;
  // A part under suction never sleeps: woken, and its idle count started again, as ODE's
  // dBodyEnable does to ODE's own (auto_disable runs after this).
  dBodyEnable(p.body);
  p.adis_steps_left = kAdisSteps;
  dBodyAddForceAtPos(p.body, 0, 0, F, seal_point[0], seal_point[1], seal_point[2]);
  const dReal* c = dBodyGetPosition(cup);
  dBodyAddForceAtPos(cup, 0, 0, -F, c[0], c[1], c[2] - cfg.hand.finger_length / 2);
  suction_on_cup = {0, 0, -F};
}

CommandReply Cell::move_to(double x, double y, double z, double wrist, bool abort_on_overload) {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  Impl& m = *impl_;
  CommandReply r;
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z) || !std::isfinite(wrist)) {
    r.reason = fmt("move_to: target (%g, %g, %g, wrist %g) is not finite", x, y, z, wrist);
    return r;
  }
  std::string why;
  if (!m.in_envelope({x, y, z}, why)) {
    r.reason = "move_to: " + why;
    return r;
  }
  if (wrist < m.cfg.envelope.wrist_lo || wrist > m.cfg.envelope.wrist_hi) {
    r.reason = fmt("move_to: wrist = %.4f rad is outside [%.4f, %.4f]", wrist, m.cfg.envelope.wrist_lo, m.cfg.envelope.wrist_hi);
    return r;
  }
  if (m.arm.state == CommandState::Running) {
    r.reason = "move_to: arm busy with command " + std::to_string(m.arm.id) + "; stop() first";
    return r;
  }
  m.begin_path({x, y, z}, 1e9, 1.0);
  m.wprof = Profile{m.ref_w, 0, wrist, m.cfg.limits.wrist_vmax, m.cfg.limits.wrist_amax};
  m.move_target = {x, y, z, wrist};
  m.arm_settle_timer = 0;
  m.arm_mode = Impl::ArmMode::Move;
  m.arm_start_force = m.hand_force;
  m.arm_abort_on_overload = abort_on_overload;
  m.arm = {m.next_id++, CommandState::Running, ""};
  r.accepted = true;
  r.id = m.arm.id;
  return r;
}

CommandReply Cell::guarded_move(const std::array<double, 3>& direction, double max_travel, double speed, bool abort_on_overload) {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  Impl& m = *impl_;
  CommandReply r;
  const double n = std::sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2]);
  if (!std::isfinite(n) || !std::isfinite(max_travel) || !std::isfinite(speed)) {
    r.reason = fmt("guarded_move: direction (%g, %g, %g), max_travel and speed must be finite", direction[0], direction[1], direction[2]);
    return r;
  }
  if (std::abs(n - 1.0) > 1e-3) {
    r.reason = fmt("guarded_move: direction must be a unit vector, |d| = %.6f", n);
    return r;
  }
  if (!(max_travel > 0) || max_travel > 1.0) {
    r.reason = fmt("guarded_move: max_travel = %g m must be in (0, 1]", max_travel);
    return r;
  }
  if (!(speed > 0) || speed > m.cfg.limits.guarded_speed_max) {
    r.reason = fmt("guarded_move: speed = %g m/s must be in (0, %g]", speed, m.cfg.limits.guarded_speed_max);
    return r;
  }
  if (m.arm.state == CommandState::Running) {
    r.reason = "guarded_move: arm busy with command " + std::to_string(m.arm.id) + "; stop() first";
    return r;
  }
  std::array<double, 3> end;
  for (std::size_t k = 0; k < 3; ++k) end[k] = m.ref[k] + direction[k] / n * max_travel;
  std::string why;
  if (!m.in_envelope(end, why)) {
    r.reason = "guarded_move: the end of the travel would leave the envelope: " + why;
    return r;
  }
  m.begin_path(end, speed, 1.0);
  m.wprof = Profile{m.ref_w, 0, m.ref_w, m.cfg.limits.wrist_vmax, m.cfg.limits.wrist_amax};
  m.guarded_tripped = false;
  m.arm_mode = Impl::ArmMode::Guarded;
  m.arm_start_force = m.hand_force;
  m.arm_abort_on_overload = abort_on_overload;
  m.arm = {m.next_id++, CommandState::Running, ""};
  r.accepted = true;
  r.id = m.arm.id;
  return r;
}

CommandReply Cell::guarded_move_down(double max_travel, double speed) { return guarded_move({0, 0, -1}, max_travel, speed); }

CommandReply Cell::open(double gap) {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  Impl& m = *impl_;
  CommandReply r;
  if (!std::isfinite(gap) || gap < 0 || gap > m.cfg.hand.max_opening) {
    r.reason = fmt("open: gap = %g m must be in [0, %g] (the hand's maximum opening)", gap, m.cfg.hand.max_opening);
    return r;
  }
  m.grip_mode = Impl::GripMode::Open;
  if (m.vacuum_hand()) m.suction = m.sealed = false, m.sealed_part = -1;  // suction off: the valve vents the cup
  else m.grip_target_pos = (gap - m.cfg.hand.max_opening) / 2;
  m.grip_timer = 0;
  m.grip = {m.next_id++, CommandState::Running, ""};
  r.accepted = true;
  r.id = m.grip.id;
  return r;
}

CommandReply Cell::close(double force) {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  Impl& m = *impl_;
  CommandReply r;
  if (m.vacuum_hand()) {
    // Suction on; the force is the vacuum's, not the command's.
    m.suction = true;
    m.grip_mode = Impl::GripMode::Close;
    m.grip_timer = 0;
    m.grip = {m.next_id++, CommandState::Running, ""};
    r.accepted = true;
    r.id = m.grip.id;
    return r;
  }
  if (!std::isfinite(force) || !(force > 0) || force > m.cfg.limits.grip_force_max) {
    r.reason = fmt("close: force = %g N must be in (0, %g] per finger", force, m.cfg.limits.grip_force_max);
    return r;
  }
  m.grip_mode = Impl::GripMode::Close;
  m.grip_force = force;
  m.grip_timer = 0;
  m.grip_still = 0;
  m.grip = {m.next_id++, CommandState::Running, ""};
  r.accepted = true;
  r.id = m.grip.id;
  return r;
}

CommandReply Cell::stop() {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  Impl& m = *impl_;
  CommandReply r;
  r.accepted = true;
  if (m.arm.state == CommandState::Running) {
    // Decelerate at the limits, never brake harder than the axes can.
    m.path.stop_soon();
    m.wprof.stop_soon();
    m.stop_requested = true;
    r.id = m.arm.id;
  }
  if (m.grip.state == CommandState::Running) {
    if (m.grip_mode == Impl::GripMode::Open && !m.vacuum_hand()) m.grip_target_pos = (dJointGetSliderPosition(m.jf1) + dJointGetSliderPosition(m.jf2)) / 2;
    m.grip.state = CommandState::Done;
    m.grip.reason = "stopped";
  }
  return r;
}

CommandReply Cell::change_tool(const std::string& tool) {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  Impl& m = *impl_;
  CommandReply r;
  if (!m.cfg.tool_changer) {
    r.reason = "change_tool: this cell has no tool changer (its hand is \"" + m.cfg.hand_name + "\"; hand \"both\" has one)";
    return r;
  }
  const int t = models::changer_tool(tool);
  if (t < 0) {
    r.reason = "change_tool: unknown tool \"" + tool + "\"; the changer holds \"" + models::kChangerTools[0]->name + "\" and \"" +
               models::kChangerTools[1]->name + "\"";
    return r;
  }
  if (m.arm.state == CommandState::Running || m.grip.state == CommandState::Running) {
    r.reason = "change_tool: the arm or the tool is busy; wait until both are idle";
    return r;
  }
  const std::array<double, 4> e = m.encoders();
  double off = 0;
  for (std::size_t k = 0; k < 3; ++k) off = std::max(off, std::abs(e[k] - models::kToolStation[k]));
  if (off > 0.002 || std::abs(e[3]) > 0.005) {
    r.reason = fmt("change_tool: the TCP is at (%.3f, %.3f, %.3f) m, not at the tool stand (", e[0], e[1], e[2]) +
               fmt("%.3f, %.3f, %.3f) m, wrist 0", models::kToolStation[0], models::kToolStation[1], models::kToolStation[2]);
    return r;
  }
  if (m.sealed || m.grasp || m.any_in_hand) {
    r.reason = "change_tool: the tool holds a part; a tool goes into its nest empty";
    return r;
  }
  m.grip = {m.next_id++, CommandState::Running, ""};
  r.accepted = true;
  r.id = m.grip.id;
  if (t == m.mounted) {
    m.grip.state = CommandState::Done;
    m.grip.reason = "mounted";
    return r;
  }
  m.tool_target = t;
  m.tool_timer = 0;
  return r;
}

const std::string& Cell::mounted_tool() const {
  static const std::string names[2] = {models::kChangerTools[0]->name, models::kChangerTools[1]->name};
  return impl_->cfg.tool_changer ? names[impl_->mounted] : impl_->cfg.hand_name;
}

int Cell::tool_changes() const { return impl_->tool_changes; }

RobotStatus Cell::status() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  const Impl& m = *impl_;
  RobotStatus s;
  const std::array<double, 4> e = m.encoders();
  s.time = m.time;
  s.x = e[0], s.y = e[1], s.z = e[2], s.wrist = e[3];
  s.gap = m.gap();
  s.moving = m.arm.state == CommandState::Running || m.grip.state == CommandState::Running;
  s.proximity = m.proximity;
  s.grasp = m.grasp;
  s.vacuum = m.vacuum;
  s.overload = m.overload;
  s.hand_force = m.hand_force;
  s.palm_contact = m.hand_touch[0];
  s.finger_contact = {m.hand_touch[1], m.hand_touch[2]};
  s.overload_detail = m.overload_detail;
  s.arm = m.arm;
  s.gripper = m.grip;
  return s;
}

}  // namespace holdsite::sim
