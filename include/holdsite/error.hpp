// Configuration errors. They are thrown only while configuring (constructors, validate()):
// once a pipeline is configured, its per-frame calls report problems through return values and
// never throw, so nothing throws across a task boundary of the executive.
#pragma once

#include <stdexcept>
#include <string>

namespace holdsite {

class ConfigError : public std::invalid_argument {
 public:
  explicit ConfigError(const std::string& what) : std::invalid_argument(what) {}
};

}  // namespace holdsite
