// The world: static cell geometry, part models, loading and settling, stepping, bookkeeping.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numeric>

#include "cell_impl.hpp"
#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite::sim {

namespace {

constexpr double kSteel = 7850.0, kIron = 7100.0, kTitanium = 4430.0;  // kg/m³

// splitmix64: a small, portable generator, so poses do not depend on the standard library's
// distributions.
struct Rng {
  std::uint64_t s;
  explicit Rng(std::uint64_t seed) : s(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
};

}  // namespace

std::recursive_mutex& ode_lock() {
  static std::recursive_mutex m;
  return m;
}

void ensure_ode() {
  static std::once_flag once;
  std::call_once(once, [] { dInitODE2(0); });
  thread_local bool thread_ready = false;
  if (!thread_ready) {
    dAllocateODEDataForThread(dAllocateMaskAll);
    thread_ready = true;
  }
}

std::string owner_name(int owner) {
  switch (owner) {
    case kBinA: return "bin A";
    case kBinB: return "bin B";
    case kSite1: return "site 1";
    case kSite2: return "site 2";
    case kCellFloor: return "cell floor";
    case kRobot: return "robot hand";
    case kParked: return "parked tool";
    case kTarget: return "calibration target";
    default: return "part " + std::to_string(owner);
  }
}

const char* to_string(PartType t) {
  switch (t) {
    case PartType::ConnectingRod: return "connecting_rod";
    case PartType::Yoke: return "yoke";
    case PartType::Cylinder: return "cylinder";
  }
  return "?";
}

const std::vector<std::string>& part_type_names() {
  static const std::vector<std::string> names{"connecting_rod", "yoke", "cylinder"};
  return names;
}

PartType part_type_from_string(const std::string& name) {
  if (name == "connecting_rod") return PartType::ConnectingRod;
  if (name == "yoke") return PartType::Yoke;
  if (name == "cylinder") return PartType::Cylinder;
  throw ConfigError("unknown part type '" + name + "': expected connecting_rod, yoke or cylinder");
}

const char* to_string(Location l) {
  switch (l) {
    case Location::BinA: return "bin_A";
    case Location::BinB: return "bin_B";
    case Location::Hand: return "hand";
    case Location::Site1: return "site_1";
    case Location::Site2: return "site_2";
    case Location::Out: return "out";
  }
  return "?";
}

const char* to_string(FallCause c) {
  switch (c) {
    case FallCause::KnockedOnDescent: return "knocked_on_descent";
    case FallCause::KnockedByHand: return "knocked_by_hand";
    case FallCause::KnockedByHeldPart: return "knocked_by_held_part";
    case FallCause::PulledWithNeighbour: return "pulled_with_neighbour";
    case FallCause::DroppedOverBin: return "dropped_over_bin";
    case FallCause::DroppedInCarry: return "dropped_in_carry";
    case FallCause::OffSite: return "off_site";
    case FallCause::Other: return "other";
  }
  return "?";
}

const char* to_string(CommandState s) {
  switch (s) {
    case CommandState::Idle: return "idle";
    case CommandState::Running: return "running";
    case CommandState::Done: return "done";
    case CommandState::Failed: return "failed";
  }
  return "?";
}

int bin_from_string(const std::string& name) {
  if (name == "A" || name == "a") return 0;
  if (name == "B" || name == "b") return 1;
  throw ConfigError("unknown bin '" + name + "': expected 'A' or 'B'");
}

void CellConfig::use_hand(const std::string& name) {
  if (name == models::kBothHands) {
    // The tool changer: the jaws mounted first (the cell starts with them), the cup in its nest.
    use_hand(models::kChangerTools[0]->name);
    hand_name = models::kBothHands;
    tool_changer = true;
    return;
  }
  const models::HandModel* m = models::find_hand(name);
  if (!m) throw ConfigError("unknown hand '" + name + "': expected one of " + models::hand_names() + ", or " + models::kBothHands);
  tool_changer = false;
  hand_name = m->name;
  hand.kind = m->kind;
  hand.max_opening = m->max_opening;
  hand.finger_thickness = m->finger_thickness;
  hand.finger_width = m->finger_width;
  hand.finger_length = m->length;
  hand.palm_length = m->palm_length;
  hand.palm_width = m->palm_width;
  hand.proximity_range = m->proximity_range;
  hand.effective_diameter = m->effective_diameter;
  hand.vacuum_kpa = m->vacuum_kpa;
  hand.bellows_stroke = m->bellows_stroke;
  hand.bellows_tilt_deg = m->bellows_tilt_deg;
  hand.lip_compliance = m->lip_compliance;
  hand.lip_stretch = m->lip_stretch;
  if (m->kind == models::HandKind::Jaws) {
    limits.grip_force_max = m->grip_force_max;
    limits.grip_force_default = m->grip_force_default;
    limits.finger_speed = m->finger_speed;
  }
}

void CellConfig::validate() const {
  const auto need = [](bool ok, const std::string& what) {
    if (!ok) throw ConfigError(what);
  };
  need(camera.size >= 16 && camera.size <= 4096, "camera.size must be in 16..4096, got " + std::to_string(camera.size));
  need(std::isfinite(camera.field) && camera.field >= 0.1 && camera.field <= 0.6, "camera.field must be in [0.1, 0.6] m");
  need(std::isfinite(camera.gain) && camera.gain > 0, "camera.gain must be finite and > 0");
  need(std::isfinite(camera.c_w) && camera.c_w > 0, "camera.c_w must be finite and > 0");
  need(std::isfinite(camera.cos_exponent) && camera.cos_exponent >= 0, "camera.cos_exponent must be finite and >= 0");
  need(std::isfinite(camera.blur_sigma) && camera.blur_sigma >= 0 && camera.blur_sigma <= 10, "camera.blur_sigma must be in [0, 10]");
  need(std::isfinite(camera.noise_sigma) && camera.noise_sigma >= 0, "camera.noise_sigma must be finite and >= 0");
  need(std::isfinite(camera.illumination_variation) && std::abs(camera.illumination_variation) < 1,
       "camera.illumination_variation must be in (-1, 1)");
  need(std::isfinite(camera.reflectance_spread) && camera.reflectance_spread >= 0 && camera.reflectance_spread < 1,
       "camera.reflectance_spread must be in [0, 1)");
  need(std::isfinite(physics.dt) && physics.dt > 0 && physics.dt <= 0.01, "physics.dt must be in (0, 0.01] s");
  need(physics.iterations >= 1 && physics.iterations <= 1000, "physics.iterations must be in 1..1000");
  need(std::isfinite(physics.mu_steel) && physics.mu_steel >= 0, "physics.mu_steel must be >= 0");
  need(std::isfinite(physics.settle_timeout) && physics.settle_timeout > 0, "physics.settle_timeout must be > 0");
  need(std::isfinite(hand.max_opening) && hand.max_opening > 0.005 && hand.max_opening < 0.2,
       "hand.max_opening must be in (0.005, 0.2) m");
  need(std::isfinite(limits.overload_force) && limits.overload_force > 0, "limits.overload_force must be > 0");
  need(tool_changer ? hand_name == models::kBothHands : models::find_hand(hand_name) != nullptr,
       "hand '" + hand_name + "' is none of " + models::hand_names() + ", " + models::kBothHands);
  if (hand.kind == models::HandKind::Vacuum) {
    need(std::isfinite(hand.effective_diameter) && hand.effective_diameter > 0 && hand.effective_diameter <= hand.max_opening,
         "hand.effective_diameter must be in (0, the lip's diameter hand.max_opening]");
    need(std::isfinite(hand.vacuum_kpa) && hand.vacuum_kpa > 0 && hand.vacuum_kpa < 101.325, "hand.vacuum_kpa must be in (0, 101.325) kPa (below ambient)");
    need(std::isfinite(hand.bellows_stroke) && hand.bellows_stroke > 0 && hand.bellows_stroke < hand.finger_length,
         "hand.bellows_stroke must be in (0, hand.finger_length)");
    need(std::isfinite(hand.bellows_tilt_deg) && hand.bellows_tilt_deg >= 0 && hand.bellows_tilt_deg < 60, "hand.bellows_tilt_deg must be in [0, 60)");
    need(std::isfinite(hand.lip_compliance) && hand.lip_compliance >= 0 && hand.lip_compliance < 0.02, "hand.lip_compliance must be in [0, 0.02) m");
    need(std::isfinite(hand.lip_stretch) && hand.lip_stretch > 0 && hand.lip_stretch < 0.02, "hand.lip_stretch must be in (0, 0.02) m");
  }
}

// ---------------------------------------------------------------------------------------------
// Construction

Cell::Impl::Impl(const CellConfig& c) : cfg(c) {
  ensure_ode();
  world = dWorldCreate();
  dWorldSetGravity(world, 0, 0, -9.81);
  dWorldSetERP(world, cfg.physics.erp);
  dWorldSetCFM(world, cfg.physics.cfm);
  dWorldSetQuickStepNumIterations(world, cfg.physics.iterations);
  // Small correcting velocity and a thin surface layer keep resting piles quiet instead of jittery.
  dWorldSetContactMaxCorrectingVel(world, 0.2);
  dWorldSetContactSurfaceLayer(world, 0.0005);
  // ODE's own auto-disable is off: auto_disable() does the same in state of ours, which a
  // checkpoint can save and restore (ODE's counters are private to it).
  dWorldSetAutoDisableFlag(world, 0);
  // One sweep-and-prune space for everything; resting parts leave it in effect by having their
  // geoms disabled (see sleep_and_wake), so a sleeping bin costs almost nothing per step.
  dyn = dSweepAndPruneSpaceCreate(nullptr, dSAP_AXES_XZY);
  // The static cell (floors, walls, sites) stays out of the sweep: its large boxes overlap
  // everything along the sweep axis. Awake geoms are tested against it directly.
  stat = dSimpleSpaceCreate(nullptr);
  contacts = dJointGroupCreate(0);
  feedback.resize(kMaxFeedback);
  feedback_side.resize(kMaxFeedback);
  feedback_other.resize(kMaxFeedback);
  ode_rng = static_cast<unsigned long>(cfg.seed ^ 0x5bd1e995u);
  build_static();
  build_robot();
  setup_cameras();
}

Cell::Impl::~Impl() {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  dJointGroupDestroy(contacts);
  dSpaceDestroy(dyn);
  dSpaceDestroy(stat);
  dWorldDestroy(world);
}

int Cell::Impl::add_static_box(double lx, double ly, double lz, const double pos[3], const dMatrix3 R, int owner, double refl) {
  dGeomID g = dCreateBox(stat, lx, ly, lz);
  dGeomSetPosition(g, pos[0], pos[1], pos[2]);
  if (R) dGeomSetRotation(g, R);
  GeomRec rec;
  rec.id = g;
  rec.shape = Shape::Box;
  rec.a = lx / 2, rec.b = ly / 2, rec.c = lz / 2;
  rec.owner = owner;
  rec.reflectance = refl;
  rec.mu = cfg.physics.mu_steel;
  geoms.push_back(rec);
  dGeomSetData(g, reinterpret_cast<void*>(static_cast<std::intptr_t>(geoms.size())));  // index + 1
  return static_cast<int>(geoms.size()) - 1;
}

void Cell::Impl::build_static() {
  const double floor_pos[3] = {0.6, 0.5, -0.05};
  add_static_box(3.0, 3.0, 0.1, floor_pos, nullptr, kCellFloor, 0.35);
  for (int b = 0; b < 2; ++b) {
    const int owner = b == 0 ? kBinA : kBinB;
    const double cx = bin_xy[b][0], cy = bin_xy[b][1];
    const double slab[3] = {cx, cy, kFloorZ / 2};
    // Dark floor: the parts stand out bright against it, as the PJ filter's plus band expects.
    add_static_box(kFloor + 0.02, kFloor + 0.02, kFloorZ, slab, nullptr, owner, 0.16);
    const double th = 0.01, slant = kWallH / std::cos(kWallSlope), reach = kWallH * std::tan(kWallSlope);
    const double len = kFloor + 2 * reach + 0.04;
    for (int side = 0; side < 4; ++side) {
      const double yaw = side * kPi / 2;
      // In the side's own frame (outward +x): the inner face runs from the floor edge up and out.
      const double ox = kFloor / 2 + reach / 2 + th / 2 * std::cos(kWallSlope);
      const double oz = kFloorZ + kWallH / 2 - th / 2 * std::sin(kWallSlope);
      const double pos[3] = {cx + ox * std::cos(yaw), cy + ox * std::sin(yaw), oz};
      dMatrix3 Rz, Ry, R;
      dRFromAxisAndAngle(Rz, 0, 0, 1, yaw);
      dRFromAxisAndAngle(Ry, 0, 1, 0, kWallSlope);
      dMultiply0_333(R, Rz, Ry);
      add_static_box(th, len, slant, pos, R, owner, 0.30);
    }
  }
  for (int s = 0; s < 2; ++s) {
    const double pos[3] = {site_xy[s][0], site_xy[s][1], kSiteZ / 2};
    add_static_box(kSiteSize, kSiteSize, kSiteZ, pos, nullptr, s == 0 ? kSite1 : kSite2, 0.25);
  }
}

// Parts: composites of primitives in a part frame; the body origin is moved to the centre of mass.
int Cell::Impl::make_part(PartType type, int bin, double refl) {
  struct Piece {
    Shape shape;
    double a, b, c;  // box: full sizes; capsule/cylinder: radius, axis length; sphere: radius
    double pos[3];
    double yaw, pitch;  // orientation of the piece's local z (capsule/cylinder axis) or box
  };
  std::vector<Piece> pieces;
  double density = kSteel, mu = cfg.physics.mu_steel;
  switch (type) {
    case PartType::ConnectingRod: {
      // Big end: hexagonal ring of six capsules, 24 mm to the tube axis, tube radius 8 mm; small
      // end: 14 mm and 6 mm; 130 mm between centres; I-less shaft 100 × 20 × 12 mm between them.
      const double Rb = 0.024, rb = 0.008, Rs = 0.014, rs = 0.006, L = 0.130;
      for (int i = 0; i < 6; ++i) {
        const double ang = kPi / 6 + i * kPi / 3;  // edge midpoints; vertices at 0° and 60°...
        const double ap = Rb * std::cos(kPi / 6);
        pieces.push_back({Shape::Capsule, rb, Rb, 0, {ap * std::cos(ang), ap * std::sin(ang), 0}, ang + kPi / 2, kPi / 2});
        const double aps = Rs * std::cos(kPi / 6);
        pieces.push_back({Shape::Capsule, rs, Rs, 0, {L + aps * std::cos(ang), aps * std::sin(ang), 0}, ang + kPi / 2, kPi / 2});
      }
      pieces.push_back({Shape::Box, 0.100, models::kConnectingRod.width, models::kConnectingRod.height, {0.070, 0, 0}, 0, 0});
      break;
    }
    case PartType::Yoke: {
      // Yoke casting (ductile iron): a 70 × 26 × 20 mm web with two 20 × 26 × 55 mm arms, a boss below.
      density = kIron;
      pieces.push_back({Shape::Box, 0.070, 0.026, 0.020, {0, 0, 0}, 0, 0});
      // The arms are the graspable section: models::kYoke.width across, its height the casting's 26 mm.
      pieces.push_back({Shape::Box, models::kYoke.width, models::kYoke.height, 0.055, {-0.025, 0, 0.0375}, 0, 0});
      pieces.push_back({Shape::Box, models::kYoke.width, models::kYoke.height, 0.055, {0.025, 0, 0.0375}, 0, 0});
      pieces.push_back({Shape::Cylinder, 0.012, 0.025, 0, {0, 0, -0.0225}, 0, 0});
      break;
    }
    case PartType::Cylinder: {
      // Large titanium cylinder: 60 mm diameter, 150 mm long.
      density = kTitanium;
      mu = cfg.physics.mu_titanium;
      pieces.push_back({Shape::Cylinder, models::kCylinder.width / 2, models::kCylinder.top_length, 0, {0, 0, 0}, 0, 0});
      break;
    }
  }
  dMass total;
  dMassSetZero(&total);
  std::vector<dMatrix3> rots(pieces.size());
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    const Piece& p = pieces[i];
    dMatrix3 Ry, Rz;
    dRFromAxisAndAngle(Rz, 0, 0, 1, p.yaw);
    dRFromAxisAndAngle(Ry, 0, 1, 0, p.pitch);
    dMultiply0_333(rots[i], Rz, Ry);
    dMass m;
    switch (p.shape) {
      case Shape::Box: dMassSetBox(&m, density, p.a, p.b, p.c); break;
      case Shape::Capsule: dMassSetCapsule(&m, density, 3, p.a, p.b); break;
      case Shape::Cylinder: dMassSetCylinder(&m, density, 3, p.a, p.b); break;
      case Shape::Sphere: dMassSetSphere(&m, density, p.a); break;
    }
    dMassRotate(&m, rots[i]);
    dMassTranslate(&m, p.pos[0], p.pos[1], p.pos[2]);
    dMassAdd(&total, &m);
  }
  const double com[3] = {total.c[0], total.c[1], total.c[2]};
  dMassTranslate(&total, -com[0], -com[1], -com[2]);
  dBodyID body = dBodyCreate(world);
  dBodySetMass(body, &total);
  PartRec rec;
  rec.type = type;
  rec.body = body;
  rec.first_geom = static_cast<int>(geoms.size());
  rec.space = dSimpleSpaceCreate(dyn);
  rec.loaded_bin = bin;
  rec.reflectance = refl;
  const int id = static_cast<int>(parts.size());
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    const Piece& p = pieces[i];
    dGeomID g = nullptr;
    GeomRec gr;
    gr.shape = p.shape;
    switch (p.shape) {
      case Shape::Box: g = dCreateBox(rec.space, p.a, p.b, p.c); gr.a = p.a / 2, gr.b = p.b / 2, gr.c = p.c / 2; break;
      case Shape::Capsule: g = dCreateCapsule(rec.space, p.a, p.b); gr.a = p.a, gr.b = p.b / 2; break;
      case Shape::Cylinder: g = dCreateCylinder(rec.space, p.a, p.b); gr.a = p.a, gr.b = p.b / 2; break;
      case Shape::Sphere: g = dCreateSphere(rec.space, p.a); gr.a = p.a; break;
    }
    dGeomSetBody(g, body);
    dGeomSetOffsetPosition(g, p.pos[0] - com[0], p.pos[1] - com[1], p.pos[2] - com[2]);
    dGeomSetOffsetRotation(g, rots[i]);
    gr.id = g;
    gr.owner = id;
    gr.reflectance = refl;
    gr.mu = mu;
    geoms.push_back(gr);
    dGeomSetData(g, reinterpret_cast<void*>(static_cast<std::intptr_t>(geoms.size())));
  }
  rec.n_geoms = static_cast<int>(pieces.size());
  parts.push_back(rec);
  live.push_back(id);
  return id;
}

// ---------------------------------------------------------------------------------------------
// Stepping

// Collision finds the touching pairs in an order that depends on the history of ODE's spaces
// (which geoms moved when), state a checkpoint cannot hold. So near_cb only collects each pair's
// contacts, the pair in a fixed order (also into dCollide, whose contacts depend on the order of
// its arguments), and make_contacts() makes the joints sorted by pair: the same world gives the
// same contacts in the same order, however it was reached.
void Cell::Impl::near_cb(void* data, dGeomID a, dGeomID b) {
  if (dGeomIsSpace(a) || dGeomIsSpace(b)) {
    dSpaceCollide2(a, b, data, &near_cb);
    return;
  }
  auto* m = static_cast<Cell::Impl*>(data);
  dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
  if (ba && ba == bb) return;
  const bool ea = ba && dBodyIsEnabled(ba), eb = bb && dBodyIsEnabled(bb);
  if (!ea && !eb) return;  // two sleepers, or a sleeper on the static world: nothing moves
  int ia = static_cast<int>(reinterpret_cast<std::intptr_t>(dGeomGetData(a)) - 1);
  int ib = static_cast<int>(reinterpret_cast<std::intptr_t>(dGeomGetData(b)) - 1);
  if (m->geoms[static_cast<std::size_t>(ia)].owner == kRobot && m->geoms[static_cast<std::size_t>(ib)].owner == kRobot) return;
  // A geom with a body goes first (ODE would otherwise swap the bodies of a contact with the static
  // world, and the force on the hand would be in the other half of its feedback); between two
  // bodies' geoms, the lower index.
  if (!ba || (bb && ib < ia)) std::swap(ia, ib), std::swap(a, b);
  PendingPair pp;
  pp.a = ia, pp.b = ib;
  pp.n = dCollide(a, b, PendingPair::kMax, pp.cg, sizeof(dContactGeom));
  if (pp.n > 0) m->pending.push_back(pp);
}

void Cell::Impl::make_contacts() {
  std::stable_sort(pending.begin(), pending.end(), [](const PendingPair& x, const PendingPair& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
  for (const PendingPair& pp : pending) {
    const GeomRec& ga = geoms[static_cast<std::size_t>(pp.a)];
    const GeomRec& gb = geoms[static_cast<std::size_t>(pp.b)];
    dBodyID ba = dGeomGetBody(ga.id), bb = dGeomGetBody(gb.id);
    const bool robot = ga.owner == kRobot || gb.owner == kRobot;
    const double mu = std::sqrt(ga.mu * gb.mu);
    const bool rolls = ga.shape == Shape::Cylinder || gb.shape == Shape::Cylinder;
    for (int i = 0; i < pp.n; ++i) {
      dContact c;
      std::memset(&c, 0, sizeof c);
      c.surface.mode = dContactApprox1 | dContactSoftERP | dContactSoftCFM;
      c.surface.mu = mu;
      c.surface.soft_erp = 0.25;
      c.surface.soft_cfm = 1e-5;
      if (rolls) {
        // ODE has no rolling resistance of its own: a cylinder would roll and rock forever.
        c.surface.mode |= dContactRolling;
        c.surface.rho = c.surface.rho2 = cfg.physics.rolling_resistance;
        c.surface.rhoN = 0;
      }
      c.geom = pp.cg[i];
      dJointID j = dJointCreateContact(world, contacts, &c);
      dJointAttach(j, ba, bb);
      ++work_contacts;
      if (robot && n_feedback < kMaxFeedback) {
        dJointSetFeedback(j, &feedback[static_cast<std::size_t>(n_feedback)]);
        feedback_side[static_cast<std::size_t>(n_feedback)] = {ga.owner == kRobot ? 1 : 0, gb.owner == kRobot ? 1 : 0};
        feedback_other[static_cast<std::size_t>(n_feedback)] = ga.owner == kRobot ? gb.owner : ga.owner;
        ++n_feedback;
      }
      if (!robot) step_max_depth = std::max(step_max_depth, static_cast<double>(pp.cg[i].depth));
    }
    touching.push_back({ga.owner, gb.owner});
    if (ga.hand_part >= 0) hand_touch_step[static_cast<std::size_t>(ga.hand_part)] = true;
    if (gb.hand_part >= 0) hand_touch_step[static_cast<std::size_t>(gb.hand_part)] = true;
    if (robot && (ga.owner >= 0 || gb.owner >= 0)) parts[static_cast<std::size_t>(std::max(ga.owner, gb.owner))].win_robot = true;
  }
  pending.clear();
}

// ODE's auto-disable looks at instantaneous speeds, and a pile's contact jitter (a few mm/s, a few
// hundredths of a rad/s) keeps whole piles awake after the hand has disturbed them. This puts a
// part to sleep when its mean speed and turning rate over a 0.1 s window are below the settle
// thresholds and the hand did not touch it in that window — the rule that defines "settled".
void Cell::Impl::rest_check() {
  if (no_hand.size() < parts.size()) no_hand.resize(parts.size(), 0);
  const double win = 100 * cfg.physics.dt;
  const double max_move = cfg.physics.settle_speed * win, max_turn = cfg.physics.settle_spin * win;
  std::vector<int> leaving;
  for (const int id : live) {
    PartRec& p = parts[static_cast<std::size_t>(id)];
    if (!dBodyIsEnabled(p.body)) {
      p.win_valid = false;
      if (cfg.site_conveyor && carry_off(p)) {  // asleep (ODE's own auto-disable too)
        leaving.push_back(id);
        continue;
      }
      const Location l = locate(id, no_hand);
      if (p.fall_cause < 0) {
        // At rest in a bin: what happened to it before no longer explains a later fall.
        if (l == Location::BinA || l == Location::BinB)
          p.hist_descent = p.hist_hand = p.hist_held_part = p.hist_in_hand = p.hist_gripped = p.hist_on_site = false;
      } else if (l == Location::Out && !p.geoms_on && p.aabb[4] < kOnCellFloor) {
        // At rest on the cell floor with nothing awake near it: swept away, like a delivered part,
        // so that fallen parts do not pile up in the world over a soak. (One out of the cell but
        // not on its floor, say across two bins' rims, stays: the hand may still meet it.)
        leaving.push_back(id);
      }
      continue;
    }
    const dReal* x = dBodyGetPosition(p.body);
    const dReal* q = dBodyGetQuaternion(p.body);
    const std::array<double, 7> now{x[0], x[1], x[2], q[0], q[1], q[2], q[3]};
    if (p.win_valid && !p.win_robot) {
      const auto& b = p.win_pose;
      const double dx = now[0] - b[0], dy = now[1] - b[1], dz = now[2] - b[2];
      const double dq = std::min(1.0, std::abs(now[3] * b[3] + now[4] * b[4] + now[5] * b[5] + now[6] * b[6]));
      if (std::sqrt(dx * dx + dy * dy + dz * dz) <= max_move && 2 * std::acos(dq) <= max_turn) {
        dBodyDisable(p.body);
        p.win_valid = false;
        if (cfg.site_conveyor && carry_off(p)) leaving.push_back(id);
        continue;
      }
    }
    p.win_pose = now;
    p.win_valid = true;
    p.win_robot = false;
  }
  for (const int id : leaving) retire(parts[static_cast<std::size_t>(id)]);
}

// ODE's auto-disable (0.16, dInternalHandleAutoDisabling), step for step and operation for
// operation, so that the world moves as it did when ODE did it: at the start of a step, after
// collision (a body with no joint, contacts included, is in the air and never sleeps), every awake
// part samples its velocities into a ring of ten; once the ring is full, a mean speed within
// kAdisLinear and turning rate within kAdisAngular counts an idle step, anything else starts the
// count again; kAdisSteps idle steps put it to sleep with its velocities zeroed. Waking by
// contact (ODE's islands) leaves the counts as they were, as ODE does.
void Cell::Impl::auto_disable() {
  constexpr double lin2 = kAdisLinear * kAdisLinear, ang2 = kAdisAngular * kAdisAngular;
  constexpr int n = static_cast<int>(std::tuple_size<decltype(PartRec::adis_samples)>::value);
  for (const int id : live) {
    PartRec& p = parts[static_cast<std::size_t>(id)];
    if (dBodyGetNumJoints(p.body) == 0 || !dBodyIsEnabled(p.body)) continue;
    ++work_awake;
    const dReal* lv = dBodyGetLinearVel(p.body);
    const dReal* av = dBodyGetAngularVel(p.body);
    p.adis_samples[static_cast<std::size_t>(p.adis_next)] = {lv[0], lv[1], lv[2], av[0], av[1], av[2]};
    if (++p.adis_next >= n) p.adis_next = 0, p.adis_ready = true;
    bool idle = false;
    if (p.adis_ready) {
      std::array<double, 6> mean = p.adis_samples[0];
      for (int i = 1; i < n; ++i)
        for (int k = 0; k < 6; ++k) mean[static_cast<std::size_t>(k)] += p.adis_samples[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
      const double r1 = 1.0 / static_cast<double>(n);
      for (double& m : mean) m *= r1;
      idle = mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2] <= lin2 &&
             mean[3] * mean[3] + mean[4] * mean[4] + mean[5] * mean[5] <= ang2;
    }
    p.adis_steps_left = idle ? p.adis_steps_left - 1 : kAdisSteps;
    if (p.adis_steps_left <= 0) {
      dBodyDisable(p.body);
      dBodySetLinearVel(p.body, 0, 0, 0);
      dBodySetAngularVel(p.body, 0, 0, 0);
    }
  }
}

void Cell::Impl::physics_step() {
  dRandSetSeed(ode_rng);
  control();
  n_feedback = 0;
  touching.clear();
  hand_touch_step = {false, false, false};
  step_max_depth = 0;
  update_collision_set();
  dSpaceCollide(dyn, this, &near_cb);
  collide_static();
  make_contacts();
  // Before auto_disable, as it was before ODE's own auto-disable at the start of the step: the
  // suction wakes the part it holds.
  if (vacuum_hand()) apply_suction();
  auto_disable();
  dWorldQuickStep(world, cfg.physics.dt);
  double f[3] = {0, 0, 0}, hardest = 0;
  for (int i = 0; i < n_feedback; ++i) {
    const dJointFeedback& fb = feedback[static_cast<std::size_t>(i)];
    const auto side = feedback_side[static_cast<std::size_t>(i)];
    double fi[3];
    for (int k = 0; k < 3; ++k) fi[k] = (side[0] ? fb.f1[k] : 0.0) + (side[1] ? fb.f2[k] : 0.0), f[k] += fi[k];
    const double mag = fi[0] * fi[0] + fi[1] * fi[1] + fi[2] * fi[2];
    if (mag > hardest) hardest = mag, hand_contact = feedback_other[static_cast<std::size_t>(i)];
  }
  // The suction pulls the part onto the lip and the cup towards the part alike: the contact force
  // it adds at the lip is no load on the wrist, which carries the part's weight and what the
  // hand runs into.
  for (int k = 0; k < 3; ++k) f[k] += suction_on_cup[static_cast<std::size_t>(k)];
  const double raw = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  // The solver's contact forces jitter from step to step; a mechanical overload sensor has mass
  // and a preloaded spring, so it sees them filtered.
  const double alpha = cfg.physics.dt / (0.005 + cfg.physics.dt);
  hand_force += alpha * (raw - hand_force);
  dJointGroupEmpty(contacts);
  hand_touch = hand_touch_step;
  ode_rng = dRandGetSeed();
  ++steps;
  time = static_cast<double>(steps) * cfg.physics.dt;
  track_history();
  if (steps % 100 == 0) rest_check();
  sense();
}

// Ground truth for the cause of a fall: each step, what touched each awake part and whether it
// is in the hand; when a part is first found out of the cell, its history names the cause.
// Costs a scan of the step's contact pairs, plus the hand's contact groups while it touches
// anything or holds a part.
void Cell::Impl::track_history() {
  const std::size_t n = parts.size();
  if (direct.size() < n) direct.resize(n, 0), no_hand.resize(n, 0);
  for (const int q : direct_ids) direct[static_cast<std::size_t>(q)] = 0;
  direct_ids.clear();
  bool robot_touch = false;
  for (const auto& pr : touching)
    if (pr[0] == kRobot || pr[1] == kRobot) {
      robot_touch = true;
      const int q = pr[0] == kRobot ? pr[1] : pr[0];
      if (q >= 0) direct[static_cast<std::size_t>(q)] = 1, direct_ids.push_back(q);
    }
  if (!robot_touch && !any_in_hand) {
    // Nothing near the hand: only a part leaving the cell on its own needs a look.
    for (const int i : live) {
      PartRec& p = parts[static_cast<std::size_t>(i)];
      if (p.carried_off >= 0 || p.fall_cause >= 0 || !dBodyIsEnabled(p.body)) continue;
      const Location l = locate(i, no_hand);
      if (l == Location::Site1 || l == Location::Site2) p.hist_on_site = true;
      if (l == Location::Out) p.fall_cause = static_cast<int>(fall_cause_of(p));
    }
    return;
  }
  const std::vector<char> in_hand = hand_set();
  for (const auto& pr : touching) {
    const int a = pr[0], b = pr[1];
    if (a >= 0 && b >= 0) {
      if (in_hand[static_cast<std::size_t>(a)] && !in_hand[static_cast<std::size_t>(b)]) parts[static_cast<std::size_t>(b)].hist_held_part = true;
      if (in_hand[static_cast<std::size_t>(b)] && !in_hand[static_cast<std::size_t>(a)]) parts[static_cast<std::size_t>(a)].hist_held_part = true;
    }
  }
  any_in_hand = false;
  for (const int id : live) {
    const auto i = static_cast<std::size_t>(id);
    PartRec& p = parts[i];
    if (p.carried_off >= 0 || p.fall_cause >= 0 || !dBodyIsEnabled(p.body)) continue;
    const Location l = locate(id, in_hand);
    if (direct[i] && !in_hand[i]) (arm_mode == ArmMode::Guarded ? p.hist_descent : p.hist_hand) = true;
    if (l == Location::Hand) {
      any_in_hand = true;
      p.hist_in_hand = true;
      if (direct[i]) p.hist_gripped = true;
      const dReal* x = dBodyGetPosition(p.body);
      p.left_hand_at = {x[0], x[1], x[2]};
    } else if (l == Location::Site1 || l == Location::Site2) {
      p.hist_on_site = true;
    } else if (l == Location::Out) {
      p.fall_cause = static_cast<int>(fall_cause_of(p));
    }
  }
}

FallCause Cell::Impl::fall_cause_of(const PartRec& p) const {
  const auto over = [](const std::array<double, 3>& x, const std::array<double, 2>& c, double half) {
    return std::abs(x[0] - c[0]) <= half && std::abs(x[1] - c[1]) <= half;
  };
  const double reach = kFloor / 2 + kWallH * std::tan(kWallSlope);
  if (p.hist_in_hand) {
    if (!p.hist_gripped) return FallCause::PulledWithNeighbour;
    for (int s = 0; s < 2; ++s)
      if (p.hist_on_site || over(p.left_hand_at, site_xy[static_cast<std::size_t>(s)], kSiteSize / 2 + 0.02)) return FallCause::OffSite;
    for (int b = 0; b < 2; ++b)
      if (over(p.left_hand_at, bin_xy[static_cast<std::size_t>(b)], reach)) return FallCause::DroppedOverBin;
    return FallCause::DroppedInCarry;
  }
  if (p.hist_on_site) return FallCause::OffSite;
  if (p.hist_descent) return FallCause::KnockedOnDescent;
  if (p.hist_hand) return FallCause::KnockedByHand;
  if (p.hist_held_part) return FallCause::KnockedByHeldPart;
  return FallCause::Other;
}

void Cell::Impl::set_geoms(const PartRec& p, bool on) {
  on ? dGeomEnable(reinterpret_cast<dGeomID>(p.space)) : dGeomDisable(reinterpret_cast<dGeomID>(p.space));
}

namespace {
void union_aabb(const PartRec& p, double box[6]) {
  dReal a[6];
  dGeomGetAABB(reinterpret_cast<dGeomID>(p.space), a);
  for (int k = 0; k < 6; ++k) box[k] = a[k];
}
bool overlap(const double a[6], const double b[6], double margin) {
  for (int k = 0; k < 3; ++k)
    if (a[2 * k + 1] + margin < b[2 * k] || b[2 * k + 1] + margin < a[2 * k]) return false;
  return true;
}
}  // namespace

// ODE's auto-disable stops integrating resting parts but still collides their geoms every step;
// in a pile that is most of the cost. A sleeping part matters to collision only if something awake
// is near it (sleeper pairs make no contacts anyway), so its geoms leave the space until an awake
// body's box comes within 5 mm of its own. ODE itself still wakes it, through the contact joints,
// exactly as it would have: the physics is unchanged, only the bookkeeping is cheaper.
void Cell::Impl::update_collision_set() {
  awake_boxes.clear();
  bool any_asleep = false;
  for (const GeomRec& g : geoms)
    if (g.owner == kRobot) {
      dReal a[6];
      dGeomGetAABB(g.id, a);
      awake_boxes.push_back({a[0], a[1], a[2], a[3], a[4], a[5]});
    }
  for (const int id : live) {
    PartRec& p = parts[static_cast<std::size_t>(id)];
    if (!dBodyIsEnabled(p.body)) {
      if (p.geoms_on) union_aabb(p, p.aabb);  // it stopped here
      any_asleep = true;
      continue;
    }
    std::array<double, 6> box;
    union_aabb(p, box.data());
    awake_boxes.push_back(box);
  }
  if (!any_asleep) return;
  for (const int id : live) {
    PartRec& p = parts[static_cast<std::size_t>(id)];
    bool want = dBodyIsEnabled(p.body) != 0;
    for (std::size_t k = 0; !want && k < awake_boxes.size(); ++k) want = overlap(p.aabb, awake_boxes[k].data(), 0.005);
    if (want != p.geoms_on) {
      set_geoms(p, want);
      p.geoms_on = want;
    }
  }
}

void Cell::Impl::collide_static() {
  if (static_boxes.empty())
    for (const GeomRec& g : geoms)
      if (g.owner < 0 && g.owner != kRobot && g.owner != kParked) {
        dReal a[6];
        dGeomGetAABB(g.id, a);
        static_boxes.push_back({{a[0], a[1], a[2], a[3], a[4], a[5]}, g.id});
      }
  const auto against_static = [&](dGeomID g) {
    dReal a[6];
    dGeomGetAABB(g, a);
    for (const auto& sb : static_boxes) {
      const double* q = sb.first.data();
      if (a[1] < q[0] || q[1] < a[0] || a[3] < q[2] || q[3] < a[2] || a[5] < q[4] || q[5] < a[4]) continue;
      near_cb(this, g, sb.second);  // a part's space descends into its geoms there
    }
  };
  for (const GeomRec& g : geoms)
    if (g.owner == kRobot) against_static(g.id);
  for (const int id : live)
    if (dBodyIsEnabled(parts[static_cast<std::size_t>(id)].body)) against_static(reinterpret_cast<dGeomID>(parts[static_cast<std::size_t>(id)].space));
}

// Parts held by the hand: contact components that touch the hand and nothing static.
std::vector<char> Cell::Impl::hand_set() const {
  const std::size_t n = parts.size();
  if (hs_up.size() < n) hs_up.resize(n), hs_flags.resize(n);
  // Only parts in the world can touch anything (`touching` holds no other), so only their entries
  // are set: the union-find and the flags cost the parts in the world, not every part ever loaded.
  enum : char { kGrounded = 1, kHandled = 2, kCompGround = 4, kCompHand = 8 };
  for (const int i : live) hs_up[static_cast<std::size_t>(i)] = i, hs_flags[static_cast<std::size_t>(i)] = 0;
  std::vector<int>& up = hs_up;
  const auto find = [&](int i) {
    while (up[static_cast<std::size_t>(i)] != i) i = up[static_cast<std::size_t>(i)] = up[static_cast<std::size_t>(up[static_cast<std::size_t>(i)])];
    return i;
  };
  for (const auto& pr : touching) {
    const int a = pr[0], b = pr[1];
    if (a >= 0 && b >= 0) {
      up[static_cast<std::size_t>(find(a))] = find(b);
    } else if (a >= 0 || b >= 0) {
      const int p = a >= 0 ? a : b, o = a >= 0 ? b : a;
      hs_flags[static_cast<std::size_t>(p)] |= o == kRobot ? kHandled : kGrounded;
    }
  }
  // A sleeping part touches nothing in `touching` (sleeper pairs are skipped), so it counts as
  // grounded: only a resting part can be asleep. A part out of the world touches nothing either,
  // alone in its component, never in the hand: only the parts in the world need a look.
  for (const int i : live)
    if (!dBodyIsEnabled(parts[static_cast<std::size_t>(i)].body)) hs_flags[static_cast<std::size_t>(i)] |= kGrounded;
  for (const int i : live) {
    const char f = hs_flags[static_cast<std::size_t>(i)];
    hs_flags[static_cast<std::size_t>(find(i))] |= static_cast<char>(((f & kGrounded) ? kCompGround : 0) | ((f & kHandled) ? kCompHand : 0));
  }
  std::vector<char> out(n, 0);
  for (const int i : live) {
    const char r = hs_flags[static_cast<std::size_t>(find(i))];
    out[static_cast<std::size_t>(i)] = (r & kCompHand) && !(r & kCompGround);
  }
  return out;
}

// A part at rest on a site's plate leaves on the conveyor: counted on its site, its last pose that
// of a part parked below the cell; true if it did (the caller then retires it).
bool Cell::Impl::carry_off(PartRec& p) {
  const dReal* x = dBodyGetPosition(p.body);
  int site = -1;
  for (int s = 0; s < 2; ++s)
    if (std::abs(x[0] - site_xy[s][0]) <= kSiteSize / 2 && std::abs(x[1] - site_xy[s][1]) <= kSiteSize / 2 && x[2] > kSiteZ - 0.005 &&
        x[2] < kSiteZ + 0.1)
      site = s;
  if (site < 0) return false;
  p.carried_off = site;
  set_geoms(p, false);
  p.geoms_on = false;
  const auto k = static_cast<double>(&p - parts.data());
  const double z = -10.0 - 0.5 * k;
  dBodySetPosition(p.body, site_xy[site][0], site_xy[site][1], z);
  const double box[6] = {site_xy[site][0] - 0.1, site_xy[site][0] + 0.1, site_xy[site][1] - 0.1, site_xy[site][1] + 0.1, z - 0.1, z + 0.1};
  for (int j = 0; j < 6; ++j) p.aabb[j] = box[j];
  return true;
}

// Takes a part that has left for good (delivered, or at rest out of the cell) out of the ODE world:
// its geoms and body destroyed, its geoms' records removed (those after it move down, keeping
// their order: contacts are sorted by geom index, and a restored checkpoint, which makes no geoms
// for such parts, numbers them the same). Only a sleeping part out of collision leaves, so no
// contact and no island changes: the world steps on as it would have. Its census record stays.
void Cell::Impl::retire(PartRec& p) {
  const int id = static_cast<int>(&p - parts.data());
  p.gone = state_of(id, std::vector<char>(parts.size(), 0));
  p.gone.awake = false;
  dSpaceDestroy(p.space);  // and its geoms: ODE's spaces clean up what they hold
  dBodyDestroy(p.body);
  p.space = nullptr;
  p.body = nullptr;
  p.geoms_on = false;
  const auto first = geoms.begin() + p.first_geom;
  geoms.erase(first, first + p.n_geoms);
  for (std::size_t g = static_cast<std::size_t>(p.first_geom); g < geoms.size(); ++g)
    dGeomSetData(geoms[g].id, reinterpret_cast<void*>(static_cast<std::intptr_t>(g + 1)));
  for (const int q : live)
    if (parts[static_cast<std::size_t>(q)].first_geom > p.first_geom) parts[static_cast<std::size_t>(q)].first_geom -= p.n_geoms;
  p.first_geom = -1;
  p.n_geoms = 0;
  live.erase(std::find(live.begin(), live.end(), id));
  count_gone(p);
}

void Cell::Impl::count_gone(const PartRec& p) {
  // Where locate() and state_of() put a part out of the world, for good.
  const Location l = p.carried_off >= 0 ? (p.carried_off == 0 ? Location::Site1 : Location::Site2) : Location::Out;
  ++gone_census[static_cast<std::size_t>(l)];
  if (l == Location::Out) ++gone_causes[static_cast<std::size_t>(p.fall_cause >= 0 ? p.fall_cause : static_cast<int>(FallCause::Other))];
}

Location Cell::Impl::locate(int i, const std::vector<char>& in_hand) const {
  const PartRec& pr = parts[static_cast<std::size_t>(i)];
  if (pr.carried_off >= 0) return pr.carried_off == 0 ? Location::Site1 : Location::Site2;
  if (!pr.body) return Location::Out;  // retired at rest out of the cell
  if (in_hand[static_cast<std::size_t>(i)]) return Location::Hand;
  const dReal* p = dBodyGetPosition(parts[static_cast<std::size_t>(i)].body);
  const double reach = kFloor / 2 + kWallH * std::tan(kWallSlope);
  for (int b = 0; b < 2; ++b)
    if (std::abs(p[0] - bin_xy[b][0]) <= reach && std::abs(p[1] - bin_xy[b][1]) <= reach && p[2] > kFloorZ - 0.01 &&
        p[2] < kFloorZ + kWallH + 0.3)
      return b == 0 ? Location::BinA : Location::BinB;
  for (int s = 0; s < 2; ++s)
    if (std::abs(p[0] - site_xy[s][0]) <= kSiteSize / 2 + 0.02 && std::abs(p[1] - site_xy[s][1]) <= kSiteSize / 2 + 0.02 &&
        p[2] > kSiteZ - 0.01 && p[2] < kSiteZ + 0.3)
      return s == 0 ? Location::Site1 : Location::Site2;
  return Location::Out;
}

// ---------------------------------------------------------------------------------------------
// Cell

Cell::Cell(const CellConfig& config) {
  config.validate();
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  impl_ = std::make_unique<Impl>(config);
}

Cell::~Cell() = default;

const CellConfig& Cell::config() const { return impl_->cfg; }
double Cell::time() const { return impl_->time; }

LoadReport Cell::load(int bin, const std::vector<PartCount>& request, int pile) {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  if (pile < 0) throw ConfigError("pile must be >= 0 (0: the next in the seed's sequence), got " + std::to_string(pile));
  int total = 0;
  for (const PartCount& pc : request) {
    if (pc.count < 0) throw ConfigError(std::string("part count for ") + to_string(pc.type) + " must be >= 0, got " + std::to_string(pc.count));
    total += pc.count;
  }
  if (total > 200) throw ConfigError("at most 200 parts per load, got " + std::to_string(total));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  Impl& m = *impl_;
  const auto t0 = std::chrono::steady_clock::now();
  const std::uint64_t n = pile > 0 ? static_cast<std::uint64_t>(pile) : ++m.loads;
  Rng rng(m.cfg.seed * 0x100000001B3ull + 0x51ED270B27ull * n + static_cast<std::uint64_t>(bin));
  LoadReport rep;
  rep.bin = bin;
  std::vector<int> fresh;
  const double cx = m.bin_xy[bin][0], cy = m.bin_xy[bin][1];
  for (const PartCount& pc : request)
    for (int k = 0; k < pc.count; ++k) {
      const double refl_base = pc.type == PartType::Cylinder ? models::kCylinder.reflectance
                                  : (pc.type == PartType::Yoke ? models::kYoke.reflectance : models::kConnectingRod.reflectance);
      const double refl = refl_base * (1.0 + m.cfg.camera.reflectance_spread * rng.uniform(-1, 1));
      const int id = m.make_part(pc.type, bin, refl);
      PartRec& part = m.parts[static_cast<std::size_t>(id)];
      // Rejection sampling of a pose that overlaps nothing placed so far, rising if the bin is crowded.
      double zlo = Impl::kFloorZ + 0.10, zhi = Impl::kFloorZ + 0.45;
      for (int attempt = 0;; ++attempt) {
        const double half = Impl::kFloor / 2 - 0.06;
        const double x = cx + rng.uniform(-half, half), y = cy + rng.uniform(-half, half), z = rng.uniform(zlo, zhi);
        // Uniform random rotation (Shoemake).
        const double u1 = rng.uniform(), u2 = rng.uniform() * 2 * kPi, u3 = rng.uniform() * 2 * kPi;
        dQuaternion q = {std::sqrt(u1) * std::cos(u3), std::sqrt(1 - u1) * std::sin(u2), std::sqrt(1 - u1) * std::cos(u2),
                         std::sqrt(u1) * std::sin(u3)};
        dBodySetPosition(part.body, x, y, z);
        dBodySetQuaternion(part.body, q);
        bool clash = false;
        for (int g = part.first_geom; g < part.first_geom + part.n_geoms && !clash; ++g) {
          dContactGeom cg[1];
          for (const int other : m.live) {  // earlier loads too: the new part may land on them
            if (other == id) continue;
            const PartRec& o = m.parts[static_cast<std::size_t>(other)];
            for (int h = o.first_geom; h < o.first_geom + o.n_geoms && !clash; ++h)
              clash = dCollide(m.geoms[static_cast<std::size_t>(g)].id, m.geoms[static_cast<std::size_t>(h)].id, 1, cg, sizeof(dContactGeom)) > 0;
            if (clash) break;
          }
          for (const GeomRec& s : m.geoms) {
            if (clash || s.owner >= 0 || s.owner == kRobot || s.owner == kParked) continue;
            clash = dCollide(m.geoms[static_cast<std::size_t>(g)].id, s.id, 1, cg, sizeof(dContactGeom)) > 0;
          }
        }
        if (!clash) break;
        if (attempt % 20 == 19) zlo += 0.05, zhi += 0.05;
      }
      dBodySetLinearVel(part.body, 0, 0, 0);
      dBodySetAngularVel(part.body, 0, 0, 0);
      dBodyEnable(part.body);
      part.adis_steps_left = Impl::kAdisSteps;  // what dBodyEnable does to ODE's own count
      fresh.push_back(id);
    }
  rep.dropped = total;
  // Settled: over the last settle_hold seconds every new part moved at a mean speed below
  // settle_speed and turned at a mean rate below settle_spin. Means over the window, not
  // instantaneous values: the contact solver leaves resting piles with a jitter of a few mm/s
  // that is not motion.
  const PhysicsParams& ph = m.cfg.physics;
  const double t_start = m.time;
  double deepest = 0;
  const int sample = std::max(1, static_cast<int>(std::lround(0.01 / ph.dt)));  // every 10 ms
  const int window = std::max(1, static_cast<int>(std::lround(ph.settle_hold / (sample * ph.dt))));
  struct Snap {
    std::vector<std::array<double, 7>> pose;
  };
  std::vector<Snap> ring(static_cast<std::size_t>(window + 1));
  // A part that fell out of the bin and came to rest on the cell floor leaves the ODE world during
  // the settling (retire: its body is gone); it stays where it was last seen, at rest.
  std::vector<std::array<double, 7>> last(fresh.size());
  const auto snap = [&](Snap& sn) {
    sn.pose.resize(fresh.size());
    for (std::size_t k = 0; k < fresh.size(); ++k) {
      dBodyID b = m.parts[static_cast<std::size_t>(fresh[k])].body;
      if (b != nullptr) {
        const dReal* x = dBodyGetPosition(b);
        const dReal* q = dBodyGetQuaternion(b);
        last[k] = {x[0], x[1], x[2], q[0], q[1], q[2], q[3]};
      }
      sn.pose[k] = last[k];
    }
  };
  long n_snaps = 0;
  snap(ring[0]);
  ++n_snaps;
  const double max_move = ph.settle_speed * ph.settle_hold, max_turn = ph.settle_spin * ph.settle_hold;
  while (m.time - t_start < ph.settle_timeout) {
    for (int k = 0; k < sample; ++k) {
      m.physics_step();
      deepest = std::max(deepest, m.step_max_depth);
    }
    Snap& now = ring[static_cast<std::size_t>(n_snaps % (window + 1))];
    snap(now);
    ++n_snaps;
    if (n_snaps <= window) continue;
    const Snap& then = ring[static_cast<std::size_t>(n_snaps % (window + 1))];
    bool still = true;
    for (std::size_t k = 0; k < fresh.size() && still; ++k) {
      const auto& a = now.pose[k];
      const auto& b = then.pose[k];
      const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
      const double dq = std::min(1.0, std::abs(a[3] * b[3] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6]));
      still = std::sqrt(dx * dx + dy * dy + dz * dz) <= max_move && 2 * std::acos(dq) <= max_turn;
    }
    if (still) {
      rep.settled = true;
      break;
    }
  }
  // A settled load is put to sleep at once instead of waiting for ODE's auto-disable, which a
  // creeping pile (a rod sliding down a wall at a millimetre a second) can hold off for long.
  // Sleepers wake when anything awake touches them.
  if (rep.settled)
    for (int id : fresh)
      if (dBodyID b = m.parts[static_cast<std::size_t>(id)].body) dBodyDisable(b);
  rep.settle_time = m.time - t_start;
  rep.max_penetration = deepest;
  rep.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

void Cell::freeze(int bin) {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  const std::vector<char> held = impl_->hand_set();
  for (const int i : impl_->live) {
    const Location l = impl_->locate(i, held);
    if ((bin == 0 && l == Location::BinA) || (bin == 1 && l == Location::BinB)) dBodyDisable(impl_->parts[static_cast<std::size_t>(i)].body);
  }
}

void Cell::step() {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  impl_->physics_step();
}

void Cell::advance(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) throw ConfigError("advance: seconds must be finite and >= 0, got " + std::to_string(seconds));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  const auto n = static_cast<std::int64_t>(std::llround(seconds / impl_->cfg.physics.dt));
  for (std::int64_t i = 0; i < n; ++i) impl_->physics_step();
}

bool Cell::wait(double timeout) {
  if (!std::isfinite(timeout) || timeout < 0) throw ConfigError("wait: timeout must be finite and >= 0, got " + std::to_string(timeout));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  Impl& m = *impl_;
  const auto n = static_cast<std::int64_t>(std::llround(timeout / m.cfg.physics.dt));
  for (std::int64_t i = 0; i < n; ++i) {
    if (m.arm.state != CommandState::Running && m.grip.state != CommandState::Running) return true;
    m.physics_step();
  }
  return m.arm.state != CommandState::Running && m.grip.state != CommandState::Running;
}

std::vector<PartState> Cell::parts() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  const Impl& m = *impl_;
  const std::vector<char> held = m.hand_set();
  std::vector<PartState> out;
  out.reserve(m.parts.size());
  for (std::size_t i = 0; i < m.parts.size(); ++i) out.push_back(m.state_of(static_cast<int>(i), held));
  return out;
}

PartState Cell::Impl::state_of(int i, const std::vector<char>& in_hand) const {
  const PartRec& p = parts[static_cast<std::size_t>(i)];
  PartState s = p.gone;
  s.id = i;
  s.type = p.type;
  s.location = locate(i, in_hand);
  s.loaded_bin = p.loaded_bin;
  // A part found out of the cell before the history could name a cause (it was placed there).
  s.fall_cause = s.location == Location::Out ? (p.fall_cause >= 0 ? p.fall_cause : static_cast<int>(FallCause::Other)) : -1;
  if (!p.body) return s;  // retired: as it was when it left
  const dReal* x = dBodyGetPosition(p.body);
  const dReal* q = dBodyGetQuaternion(p.body);
  s.position = {x[0], x[1], x[2]};
  s.quaternion = {q[0], q[1], q[2], q[3]};
  s.awake = dBodyIsEnabled(p.body) != 0;
  dMass mass;
  dBodyGetMass(p.body, &mass);
  s.mass = mass.mass;
  // The shaft is a rod's last piece, the web a yoke's first; a cylinder's axis is its local z.
  const int g = p.first_geom + (p.type == PartType::ConnectingRod ? p.n_geoms - 1 : 0);
  const dReal* gp = dGeomGetPosition(geoms[static_cast<std::size_t>(g)].id);
  const dReal* gR = dGeomGetRotation(geoms[static_cast<std::size_t>(g)].id);
  const int col = p.type == PartType::Cylinder ? 2 : 0;
  s.feature_centre = {gp[0], gp[1], gp[2]};
  s.feature_axis = {gR[col], gR[4 + col], gR[8 + col]};
  return s;
}

std::vector<int> Cell::parts_in_hand() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  const std::vector<char> held = impl_->hand_set();
  std::vector<int> out;
  for (std::size_t i = 0; i < held.size(); ++i)
    if (held[i]) out.push_back(static_cast<int>(i));
  return out;
}

Cell::Work Cell::work() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  return {impl_->steps, impl_->work_contacts, impl_->work_awake};
}

int Cell::parts_in_world() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  return static_cast<int>(impl_->live.size());
}

Cell::Tally Cell::tally() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  const Impl& m = *impl_;
  const std::vector<char> held = m.hand_set();
  Tally t;
  t.census = m.gone_census;
  t.fallen_by_cause = m.gone_causes;
  for (const int i : m.live) {
    const Location l = m.locate(i, held);
    ++t.census[static_cast<std::size_t>(l)];
    // As state_of(): a part found out of the cell before its history named a cause was placed there.
    const int cause = m.parts[static_cast<std::size_t>(i)].fall_cause;
    if (l == Location::Out) ++t.fallen_by_cause[static_cast<std::size_t>(cause >= 0 ? cause : static_cast<int>(FallCause::Other))];
    if (held[static_cast<std::size_t>(i)]) t.in_hand.push_back(i);
  }
  std::sort(t.in_hand.begin(), t.in_hand.end());
  return t;
}

std::array<int, 6> Cell::census() const { return tally().census; }

std::array<int, kFallCauses> Cell::fallen_by_cause() const { return tally().fallen_by_cause; }

void Cell::Impl::penetration_cb(void* data, dGeomID a, dGeomID b) {
  if (dGeomIsSpace(a) || dGeomIsSpace(b)) {
    dSpaceCollide2(a, b, data, &penetration_cb);
    return;
  }
  auto* m = static_cast<Cell::Impl*>(data);
  dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
  if (ba && ba == bb) return;
  const GeomRec& ga = m->geoms[static_cast<std::size_t>(reinterpret_cast<std::intptr_t>(dGeomGetData(a)) - 1)];
  const GeomRec& gb = m->geoms[static_cast<std::size_t>(reinterpret_cast<std::intptr_t>(dGeomGetData(b)) - 1)];
  if (ga.owner == kRobot || gb.owner == kRobot) return;
  dContactGeom cg[6];
  const int n = dCollide(a, b, 6, cg, sizeof(dContactGeom));
  for (int i = 0; i < n; ++i)
    if (cg[i].depth > m->pen_depth) {
      m->pen_depth = cg[i].depth;
      m->pen_who = owner_name(ga.owner) + " / " + owner_name(gb.owner);
    }
}

std::pair<double, std::string> Cell::max_penetration() const {
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  Impl& m = *impl_;
  m.pen_depth = 0;
  m.pen_who.clear();
  // Sleeping parts' geoms are out of collision: bring them back for this one pass.
  for (const int i : m.live)
    if (!m.parts[static_cast<std::size_t>(i)].geoms_on) m.set_geoms(m.parts[static_cast<std::size_t>(i)], true);
  dSpaceCollide(m.dyn, &m, &Impl::penetration_cb);
  dSpaceCollide2(reinterpret_cast<dGeomID>(m.stat), reinterpret_cast<dGeomID>(m.dyn), &m, &Impl::penetration_cb);
  for (const int i : m.live)
    if (!m.parts[static_cast<std::size_t>(i)].geoms_on) m.set_geoms(m.parts[static_cast<std::size_t>(i)], false);
  return {m.pen_depth, m.pen_who};
}

std::array<double, 3> Cell::bin_floor_centre(int bin) const {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  return {impl_->bin_xy[bin][0], impl_->bin_xy[bin][1], Impl::kFloorZ};
}
double Cell::bin_floor_size() const { return Impl::kFloor; }
double Cell::bin_wall_height() const { return Impl::kWallH; }
std::array<double, 3> Cell::site_centre(int site) const {
  if (site != 0 && site != 1) throw ConfigError("site must be 0 (1) or 1 (2), got " + std::to_string(site));
  return {impl_->site_xy[site][0], impl_->site_xy[site][1], Impl::kSiteZ};
}
double Cell::shaft_width() const { return models::kConnectingRod.width; }
const std::string& Cell::hand_name() const { return impl_->hand_label; }

}  // namespace holdsite::sim
