// The controller's TOML file: one table of documented keys per configuration struct. The key
// table below is the single source of the keys, their defaults (a default-constructed
// ControllerConfig) and their documentation (describe_controller_config, docs/cli.md).
#include <cctype>
#include <cmath>
#include <functional>
#include <map>
#include <sstream>

#include "holdsite/control/controller_config.hpp"
#include "holdsite/error.hpp"
#include "holdsite/vision/orientation.hpp"
#include "holdsite/units.hpp"

namespace holdsite {
namespace {

using Type = ConfigType;
using Value = ConfigValue;

struct Key {
  const char* table;
  const char* name;
  Type type;
  const char* doc;
  const char* field;  // the ControllerConfig member it sets
  std::function<void(ControllerConfig&, const Value&)> set;
  std::function<std::string(const ControllerConfig&)> get;
};

std::string num(double v) {
  std::ostringstream o;
  o.precision(10);
  o << v;
  std::string s = o.str();
  if (s.find_first_of(".eE") == std::string::npos && s.find("inf") == std::string::npos) s += ".0";
  return s;
}
std::string vec(const double* v, int n) {
  std::string s = "[";
  for (int i = 0; i < n; ++i) s += (i ? ", " : "") + num(v[i]);
  return s + "]";
}

// "a, b,c" -> {"a", "b", "c"}: a list of names in one TOML string (the parser's arrays hold numbers).
std::vector<std::string> split_names(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t a = 0, b = item.size();
    while (a < b && std::isspace(static_cast<unsigned char>(item[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(item[b - 1]))) --b;
    if (b > a) out.push_back(item.substr(a, b - a));
  }
  return out;
}
std::string join_names(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ",") + n;
  return s;
}

#define D(field) #field, [](ControllerConfig& c, const Value& v) { c.field = v.num; }, [](const ControllerConfig& c) { return num(c.field); }
#define I(field) \
  #field, [](ControllerConfig& c, const Value& v) { c.field = static_cast<int>(v.num); }, [](const ControllerConfig& c) { return std::to_string(c.field); }
#define B(field) \
  #field, [](ControllerConfig& c, const Value& v) { c.field = v.boolean; }, [](const ControllerConfig& c) { return std::string(c.field ? "true" : "false"); }
#define V2(field) \
  #field, [](ControllerConfig& c, const Value& v) { c.field = {v.vec[0], v.vec[1]}; }, [](const ControllerConfig& c) { return vec(c.field.data(), 2); }
#define V3(field)                                                                                                    \
  #field, [](ControllerConfig& c, const Value& v) { c.field = {v.vec[0], v.vec[1], v.vec[2]}; }, [](const ControllerConfig& c) { \
    return vec(c.field.data(), 3);                                                                                   \
  }

const std::vector<Key>& keys() {
  static const std::vector<Key> k = {
      {"detector", "W", Type::Int, "PJ window width across the jaws, pixels (odd)", I(detector.window.W)},
      {"detector", "Lm", Type::Int, "length of each minus band (where a jaw goes down), pixels", I(detector.window.Lm)},
      {"detector", "Lp", Type::Int, "length of the plus band (the part between the jaws), pixels (odd)", I(detector.window.Lp)},
      {"detector", "S", Type::Int, "holdsites kept per image at most", I(detector.S)},
      {"detector", "T", Type::Double, "threshold on M = R0 + R90, gray levels; none above it: the bin is empty", D(detector.T)},
      {"detector", "D", Type::Double, "minimum distance between holdsites, pixels", D(detector.D)},
      {"detector", "stride", Type::Int, "filter output sampling step, pixels (2: the paper's half resolution)", I(detector.stride)},
      {"detector", "method", Type::String,
       "vision strategy: \"pj\" (the matched filter), or the baselines \"blind\" (random site and angle) and "
       "\"brightest\" (brightest spot, angle from the local gradient)",
       "vision_method",
       [](ControllerConfig& c, const Value& v) { c.vision_method = proposer_method_from_string(v.str); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.vision_method)) + "\""; }},
      {"detector", "angle_method", Type::String, "\"paper\" (4 filters, Eqs. 18-19) or \"steerable\"",
       "detector.angle_method",
       [](ControllerConfig& c, const Value& v) { c.detector.angle_method = angle_method_from_string(v.str.c_str()); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.detector.angle_method)) + "\""; }},
      {"detector", "rank", Type::String,
       "\"clearance\" (the candidates re-ranked by their worse jaw band at the estimated angle) or \"magnitude\" "
       "(the paper's list, ranked by M)",
       "detector.rank",
       [](ControllerConfig& c, const Value& v) { c.detector.rank = rank_from_string(v.str.c_str()); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.detector.rank)) + "\""; }},
      {"detector", "candidates", Type::Int, "rank = \"clearance\": the first max(S, candidates) peaks of the ordered list are re-ranked (1..64)",
       I(detector.candidates)},
      {"rescore", "filter", Type::String,
       "\"designed\": filters designed from the part and hand models for rescore.parts, rendered at start-up at the "
       "calibrated scale; \"none\": no rescoring, the PJ order goes to the arm; else a filter file of holdsite "
       "design-filter / holdsite train (JSON)",
       "rescore.filter",
       [](ControllerConfig& c, const Value& v) { c.rescore.filter = v.str; },
       [](const ControllerConfig& c) { return "\"" + c.rescore.filter + "\""; }},
      {"rescore", "parts", Type::String,
       "part types in the bins, comma-separated (connecting_rod, yoke, cylinder): one designed filter each, a candidate "
       "scored by the best of them",
       "rescore.parts", [](ControllerConfig& c, const Value& v) { c.rescore.parts = split_names(v.str); },
       [](const ControllerConfig& c) { return "\"" + join_names(c.rescore.parts) + "\""; }},
      {"rescore", "candidates", Type::Int, "PJ candidates the filter re-ranks (the detector keeps this many instead of S), 1..16",
       I(rescore.candidates)},
      {"rescore", "score", Type::String, "\"file\" (the filter file's), \"ncc\" (normalised correlation) or \"mf\" (filter output)",
       "rescore.score",
       [](ControllerConfig& c, const Value& v) {
         // "file" is no score of its own: the filter file's is used.
         if (v.str == "file") return c.rescore.score.reset();
         if (v.str != "ncc" && v.str != "mf")
           throw ConfigError("rescore.score must be \"file\", \"ncc\" or \"mf\", got \"" + v.str + "\"");
         c.rescore.score = rescore_score_from_string(v.str);
       },
       [](const ControllerConfig& c) { return "\"" + std::string(c.rescore.score ? to_string(*c.rescore.score) : "file") + "\""; }},
      {"rescore", "pj_sizes", Type::Bool, "take the PJ window (W, Lm, Lp) from the filter file too", B(rescore.pj_sizes)},
      {"memory", "radius", Type::Double, "a failed site inhibits this disc, pixels", D(memory.radius)},
      {"memory", "images", Type::Int, "for this many images of its bin (K)", I(memory.images)},
      {"memory", "max_failures", Type::Int, "failures after which a site stays inhibited (n)", I(memory.max_failures)},
      {"memory", "capacity", Type::Int, "sites remembered per bin", I(memory.capacity)},
      {"cpu", "model", Type::String, "vision cost on the simulated clock: \"ops\" (operations x ns_per_op), \"measured\" (CPU time), \"lsi2\"",
       "cpu.model",
       [](ControllerConfig& c, const Value& v) { c.cpu.model = cpu_model_from_string(v.str); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.cpu.model)) + "\""; }},
      {"cpu", "ns_per_op", Type::Double, "ops model: simulated ns per detector operation (0: free vision)", D(cpu.ns_per_op)},
      {"cpu", "measured_scale", Type::Double, "measured model: simulated s per measured CPU s", D(cpu.measured_scale)},
      {"cpu", "lsi2_frame_seconds", Type::Double, "lsi2 model: cost of the 128x128 reference frame, s", D(cpu.lsi2_frame_seconds)},
      {"executive", "idle_grant_seconds", Type::Double, "advance granted to the cell when no task runs (stops at the next event), s",
       "executive.idle_grant_utime",
       [](ControllerConfig& c, const Value& v) { c.executive.idle_grant_utime = seconds_to_utime(v.num); },
       [](const ControllerConfig& c) { return num(utime_to_seconds(c.executive.idle_grant_utime)); }},
      {"executive", "max_slice_seconds", Type::Double,
       "most of a vision slice charged before the arm is re-checked (a longer slice is paid in such quanta; 0: whole slices), s",
       "executive.max_slice_utime",
       [](ControllerConfig& c, const Value& v) {
         if (!(v.num >= 0.0 && v.num <= 60.0)) throw ConfigError("executive.max_slice_seconds must be in 0..60 s, got " + num(v.num));
         c.executive.max_slice_utime = seconds_to_utime(v.num);
       },
       [](const ControllerConfig& c) { return num(utime_to_seconds(c.executive.max_slice_utime)); }},
      {"cell", "bin_a_center", Type::Vec2, "bin A floor centre (x, y), m, robot frame", V2(cell.bin_center[0])},
      {"cell", "bin_b_center", Type::Vec2, "bin B floor centre (x, y), m, robot frame", V2(cell.bin_center[1])},
      {"cell", "floor_z", Type::Double, "top of the bins' floors, m, robot frame", D(cell.floor_z)},
      {"cell", "bin_size", Type::Double, "side of a bin's square floor, m", D(cell.bin_size)},
      {"cell", "receive_a", Type::Vec3, "release pose over bin A's receiving site (x, y, z), m", V3(cell.receive[0])},
      {"cell", "receive_b", Type::Vec3, "release pose over bin B's receiving site (x, y, z), m", V3(cell.receive[1])},
      {"cell", "home", Type::Vec3, "HOME pose between the bins, clear of both views (x, y, z), m", V3(cell.home)},
      {"cell", "clear_margin", Type::Double, "the hand is clear of a camera's view this far outside its footprint, m", D(cell.clear_margin)},
      {"cell", "site_margin", Type::Double, "holdsites farther than this outside a bin's floor (over the rim) are not tried, m", D(cell.site_margin)},
      {"arm", "approach_z", Type::Double, "height of the approach point on a holdsite's line of sight, m", D(arm.approach_z)},
      {"arm", "transit_z", Type::Double, "a held part is carried to its receiving site at least this high, m", D(arm.transit_z)},
      {"arm", "guarded_speed", Type::Double, "speed of the guarded move down the line of sight, m/s", D(arm.guarded_speed)},
      {"arm", "floor_clearance", Type::Double, "the guarded move ends at most this far above the floor, m", D(arm.floor_clearance)},
      {"arm", "open_width", Type::Double, "jaw opening for a grasp, m", D(arm.open_width)},
      {"arm", "grasp_depth", Type::Double, "after the proximity trip the hand goes on down this far before closing, m", D(arm.grasp_depth)},
      {"arm", "grip_force", Type::Double, "closing force per finger, N", D(arm.grip_force)},
      {"arm", "wrist_plane_dz", Type::Double, "image angles become wrist angles on the plane this far above the floor, m", D(arm.wrist_plane_dz)},
      {"arm", "held_min_gap", Type::Double, "if > 0: jaws stopped at least this far apart after the lift also count as holding; 0: grasp sensor alone, m", D(arm.held_min_gap)},
      {"arm", "carry_min_gap", Type::Double, "while a part is carried, jaws held this far apart by the grip also count as holding it, m", D(arm.carry_min_gap)},
      {"arm", "gripper_timeout", Type::Double, "an OPEN or CLOSE not finished by then counts as finished, s", D(arm.gripper_timeout)},
      {"calibration", "nx", Type::Int, "target dots along robot x", I(calibration.target.nx)},
      {"calibration", "ny", Type::Int, "target dots along robot y", I(calibration.target.ny)},
      {"calibration", "pitch", Type::Double, "target dot pitch, m", D(calibration.target.pitch)},
      {"calibration", "missing_corner", Type::Bool, "the target's dot at grid (0, 0) is left out", B(calibration.target.missing_corner)},
      {"calibration", "dark_dots", Type::Bool, "dark dots on a bright plate (false: bright on dark)", B(calibration.target.dark_dots)},
      {"calibration", "prior_u", Type::Vec2, "robot-frame direction image +u (columns) roughly points to", V2(calibration.target.prior_u)},
      {"calibration", "prior_v", Type::Vec2, "robot-frame direction image +v (rows, down) roughly points to", V2(calibration.target.prior_v)},
      {"calibration", "z_low", Type::Double, "lower target plane, m, robot frame", D(calibration.z_low)},
      {"calibration", "z_high", Type::Double, "upper target plane, m, robot frame", D(calibration.z_high)},
      {"session", "image_width", Type::Int, "camera image width, pixels", I(image_width)},
      {"session", "image_height", Type::Int, "camera image height, pixels", I(image_height)},
      {"session", "max_attempts", Type::Int, "holdsites tried per image (the paper: 3)", I(max_attempts)},
      {"session", "max_sim_seconds", Type::Double, "give up after this much simulated time, s",
       "max_session_utime",
       [](ControllerConfig& c, const Value& v) { c.max_session_utime = seconds_to_utime(v.num); },
       [](const ControllerConfig& c) { return num(utime_to_seconds(c.max_session_utime)); }},
      {"session", "cell_timeout", Type::Double,
       "holdsited: wall-clock seconds without a message from the cell before it is reported lost (commands are held meanwhile), s",
       D(cell_timeout)},
  };
  return k;
}

std::string trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

std::string strip_comment(const std::string& line) {
  bool in_str = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    if (line[i] == '"') in_str = !in_str;
    if (line[i] == '#' && !in_str) return line.substr(0, i);
  }
  return line;
}

bool parse_number(const std::string& t, double& out, bool& is_int) {
  std::string s;
  for (char ch : t)
    if (ch != '_') s += ch;
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || !std::isfinite(out)) return false;
  is_int = s.find_first_of(".eE") == std::string::npos;
  return true;
}

Value parse_value(const std::string& raw, const std::string& where) {
  Value v;
  const std::string t = trim(raw);
  if (t == "true" || t == "false") {
    v.type = Type::Bool;
    v.boolean = t == "true";
  } else if (t.size() >= 2 && t.front() == '"' && t.back() == '"') {
    v.type = Type::String;
    v.str = t.substr(1, t.size() - 2);
  } else if (!t.empty() && t.front() == '[') {
    if (t.back() != ']') throw ConfigError(where + ": unterminated array (arrays must be on one line)");
    v.type = Type::Vec3;
    std::stringstream ss(t.substr(1, t.size() - 2));
    std::string item;
    while (std::getline(ss, item, ',')) {
      if (trim(item).empty()) continue;
      double d;
      bool is_int;
      if (!parse_number(trim(item), d, is_int)) throw ConfigError(where + ": array item '" + trim(item) + "' is not a number");
      v.vec.push_back(d);
    }
  } else {
    v.type = Type::Double;
    if (!parse_number(t, v.num, v.is_int)) throw ConfigError(where + ": '" + t + "' is not a number, boolean, \"string\" or [array]");
  }
  return v;
}

const char* type_name(Type t) {
  switch (t) {
    case Type::Int: return "an integer";
    case Type::Double: return "a number";
    case Type::Bool: return "true or false";
    case Type::String: return "a \"string\"";
    case Type::Vec2: return "an array of 2 numbers";
    case Type::Vec3: return "an array of 3 numbers";
  }
  return "?";
}

// One key's value: its type checked, then its setter.
void set_key(const Key& k, ControllerConfig& c, const Value& v, const std::string& where) {
  bool ok = false;
  switch (k.type) {
    case Type::Int: ok = v.type == Type::Double && v.is_int; break;
    case Type::Double: ok = v.type == Type::Double; break;
    case Type::Bool: ok = v.type == Type::Bool; break;
    case Type::String: ok = v.type == Type::String; break;
    case Type::Vec2: ok = v.type == Type::Vec3 && v.vec.size() == 2; break;
    case Type::Vec3: ok = v.type == Type::Vec3 && v.vec.size() == 3; break;
  }
  if (!ok) throw ConfigError(where + k.table + "." + k.name + " must be " + type_name(k.type));
  k.set(c, v);
}

}  // namespace

const char* to_string(ConfigType t) {
  switch (t) {
    case ConfigType::Int: return "int";
    case ConfigType::Double: return "float";
    case ConfigType::Bool: return "bool";
    case ConfigType::String: return "str";
    case ConfigType::Vec2: return "vec2";
    case ConfigType::Vec3: return "vec3";
  }
  return "?";
}

std::vector<ConfigKeyInfo> controller_config_keys() {
  const ControllerConfig defaults;
  std::vector<ConfigKeyInfo> out;
  for (const auto& k : keys()) out.push_back({k.table, k.name, k.type, k.get(defaults), k.doc, k.field});
  return out;
}

void set_config_key(ControllerConfig& c, const std::string& table, const std::string& name, const ConfigValue& v,
                    const std::string& where) {
  for (const auto& k : keys())
    if (table == k.table && name == k.name) return set_key(k, c, v, where);
  throw ConfigError(where + "unknown key '" + name + "' in [" + table + "] (holdsited --print-config lists every key)");
}

void ControllerConfig::validate() const {
  rescore.validate();
  detector.validate();
  memory.validate();
  cpu.validate();
  executive.validate();
  calibration.target.validate();
  if (image_width < 16 || image_height < 16) throw ConfigError("image_width and image_height must be >= 16 pixels");
  if (max_attempts < 1 || max_attempts > 3) throw ConfigError("session.max_attempts must be 1, 2 or 3");
  if (!(calibration.z_high > calibration.z_low)) throw ConfigError("calibration.z_high must be above calibration.z_low");
  if (!(arm.approach_z > calibration.z_high)) throw ConfigError("arm.approach_z must be above calibration.z_high");
  if (!(arm.transit_z >= arm.approach_z)) throw ConfigError("arm.transit_z must be at least arm.approach_z");
  if (!(arm.guarded_speed > 0)) throw ConfigError("arm.guarded_speed must be > 0 m/s");
  if (!(arm.open_width > 0)) throw ConfigError("arm.open_width must be > 0 m");
  if (!(arm.grasp_depth >= 0 && arm.grasp_depth <= 0.05)) throw ConfigError("arm.grasp_depth must be in [0, 0.05] m");
  if (!(arm.grip_force > 0)) throw ConfigError("arm.grip_force must be > 0 N");
  if (!(arm.carry_min_gap > 0 && arm.carry_min_gap < arm.open_width)) throw ConfigError("arm.carry_min_gap must be in (0, arm.open_width) m");
  if (!(arm.gripper_timeout > 0)) throw ConfigError("arm.gripper_timeout must be > 0 s");
  if (!(arm.held_min_gap >= 0 && arm.held_min_gap < arm.open_width)) throw ConfigError("arm.held_min_gap must be in [0, arm.open_width) m");
  if (max_session_utime <= 0) throw ConfigError("session.max_sim_seconds must be > 0");
  if (!(cell_timeout > 0)) throw ConfigError("session.cell_timeout must be > 0 s");
}

ControllerConfig parse_controller_config(const std::string& text, const std::string& source) {
  ControllerConfig c;
  std::map<std::string, const Key*> by_name;
  for (const auto& k : keys()) by_name[std::string(k.table) + "." + k.name] = &k;
  std::stringstream in(text);
  std::string line, table;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string where = source + ":" + std::to_string(lineno);
    line = trim(strip_comment(line));
    if (line.empty()) continue;
    if (line.front() == '[') {
      if (line.back() != ']') throw ConfigError(where + ": bad table header '" + line + "'");
      table = trim(line.substr(1, line.size() - 2));
      bool known = false;
      for (const auto& k : keys()) known |= table == k.table;
      if (!known) throw ConfigError(where + ": unknown table [" + table + "]; known: detector, rescore, memory, cpu, executive, cell, arm, calibration, session");
      continue;
    }
    const auto eq = line.find('=');
    if (eq == std::string::npos) throw ConfigError(where + ": expected key = value, got '" + line + "'");
    const std::string name = trim(line.substr(0, eq));
    const std::string full = table + "." + name;
    auto it = by_name.find(full);
    if (it == by_name.end()) throw ConfigError(where + ": unknown key '" + name + "' in [" + table + "] (holdsited --print-config lists every key)");
    set_key(*it->second, c, parse_value(line.substr(eq + 1), where + ": " + full), where + ": ");
  }
  if (c.rescore.enabled() && !c.rescore.designed() && !c.rescore.filter.empty()) {
    // Loaded here, once, so that a bad file is a configuration error naming it, and the vision
    // task gets the template without touching the file system.
    try {
      c.rescore.file = read_filter_file(c.rescore.filter);
    } catch (const ConfigError& e) {
      throw ConfigError(source + ": [rescore] filter: " + e.what());
    }
    if (c.rescore.pj_sizes) c.detector.window = PJWindow{c.rescore.file.W, c.rescore.file.Lm, c.rescore.file.Lp};
  }
  try {
    c.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  }
  return c;
}

std::string describe_controller_config() {
  const ControllerConfig c;
  std::string out = "# holdsited / holdsite run configuration: every key with its default.\n";
  std::string table;
  for (const auto& k : keys()) {
    if (table != k.table) {
      table = k.table;
      out += "\n[" + table + "]\n";
    }
    out += std::string(k.name) + " = " + k.get(c) + "  # " + k.doc + "\n";
  }
  return out;
}

}  // namespace holdsite
