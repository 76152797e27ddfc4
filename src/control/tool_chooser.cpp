#include "holdsite/control/tool_chooser.hpp"

#include "holdsite/models.hpp"

namespace holdsite {

ToolChoice choose_tool(const ToolsConfig& config, const std::array<ToolTally, 2>& tally, int mounted,
                       const std::array<bool, 2>& has_site) {
  ToolChoice c;
  const std::array<double, 2> prior[2] = {config.prior_pj, config.prior_vacuum};
  for (std::size_t t = 0; t < 2; ++t) {
    const double a = prior[t][0] + tally[t].successes;
    const double b = prior[t][1] + (tally[t].attempts - tally[t].successes);
    c.rate[t] = a / (a + b);
    const double seconds = config.attempt_seconds + (static_cast<int>(t) == mounted ? 0.0 : config.change_seconds);
    c.value[t] = has_site[t] ? c.rate[t] / seconds : 0.0;
  }
  if (!has_site[0] && !has_site[1]) return c;
  if (!has_site[0] || !has_site[1]) {
    const int only = has_site[0] ? 0 : 1;
    if (c.rate[static_cast<std::size_t>(only)] >= config.min_rate) c.tool = only;
    return c;
  }
  const int other = mounted == 0 ? 1 : 0;
  const int keep = mounted == 1 ? 1 : 0;
  c.tool = c.value[static_cast<std::size_t>(other)] > c.value[static_cast<std::size_t>(keep)] ? other : keep;
  return c;
}

bool jaws_hold_any(const ControllerConfig& config) {
  if (config.rescore.parts.empty()) return true;
  for (const std::string& name : config.rescore.parts) {
    const models::PartSection* s = models::find_part(name);
    // The same rule as the designed filters' (designed.cpp): a section as wide as the opening is not theirs.
    if (!s || s->width < config.arm.open_width) return true;
  }
  return false;
}

}  // namespace holdsite
