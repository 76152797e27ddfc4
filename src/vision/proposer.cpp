#include "holdsite/vision/proposer.hpp"

#include "holdsite/error.hpp"
#include "holdsite/vision/baselines.hpp"
#include "holdsite/vision/cup_proposer.hpp"
#include "holdsite/vision/detector.hpp"

namespace holdsite {

const char* to_string(ProposerMethod m) {
  switch (m) {
    case ProposerMethod::Pj: return "pj";
    case ProposerMethod::Blind: return "blind";
    case ProposerMethod::Brightest: return "brightest";
    case ProposerMethod::Cup: return "cup";
  }
  return "?";
}

ProposerMethod proposer_method_from_string(const std::string& name) {
  if (name == "pj") return ProposerMethod::Pj;
  if (name == "blind") return ProposerMethod::Blind;
  if (name == "brightest") return ProposerMethod::Brightest;
  if (name == "cup") return ProposerMethod::Cup;
  throw ConfigError("detector.method must be \"pj\", \"cup\", \"blind\" or \"brightest\", got \"" + name + "\"");
}

std::unique_ptr<Proposer> make_proposer(ProposerMethod method, const DetectorConfig& config, int width, int height,
                                        std::uint64_t seed) {
  switch (method) {
    case ProposerMethod::Pj: return std::make_unique<Detector>(config, width, height);
    case ProposerMethod::Blind: return std::make_unique<BlindProposer>(config, width, height, seed);
    case ProposerMethod::Brightest: return std::make_unique<BrightestSpotProposer>(config, width, height);
    case ProposerMethod::Cup: return std::make_unique<CupProposer>(config, width, height);
  }
  throw ConfigError("unknown proposer method " + std::to_string(static_cast<int>(method)));
}

}  // namespace holdsite
