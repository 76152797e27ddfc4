// With both tools on the tool changer ([arm] hand = "both"), which tool an attempt uses: the one
// whose expected parts per second is higher, from its success rate so far in the session.
#pragma once

#include <array>

#include "holdsite/control/controller_config.hpp"

namespace holdsite {

// One tool's attempts and successes so far in the session.
struct ToolTally {
  int attempts = 0, successes = 0;
};

struct ToolChoice {
  int tool = -1;                   // models::kChangerTools index (0 the jaws, 1 the cup); -1: neither has a site
  std::array<double, 2> rate{};    // each tool's success rate: the mean of its Beta posterior
  std::array<double, 2> value{};   // each tool's expected parts per second (0: it has no site to try)
};

// Each tool t's rate is the mean of Beta(a_t + successes, b_t + failures) from its prior
// [tools] prior_<tool> = [a_t, b_t]; its value is rate / (attempt_seconds + change_seconds when
// t is not the mounted tool), 0 when it has no site. The higher value wins; a tie keeps the
// mounted tool; a tool alone with a site is taken only while its rate is at least [tools]
// min_rate. Pure arithmetic: tests check it against a direct computation.
ToolChoice choose_tool(const ToolsConfig& config, const std::array<ToolTally, 2>& tally, int mounted,
                       const std::array<bool, 2>& has_site);

// Whether the jaws ([arm] open_width) can close on any part type the bins hold ([rescore] parts,
// the operator's word, as the designed filters read it): one narrower than their opening, or a
// name that is no part model, or none named (nothing known against them). With both tools a bin of only wider
// parts (the pj jaws' 30 mm on the 60 mm cylinders) gets no jaw attempt: the PJ filter still
// finds a crest between two darker flanks on a cylinder, and every attempt there is lost.
bool jaws_hold_any(const ControllerConfig& config);

}  // namespace holdsite
