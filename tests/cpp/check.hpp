// The C++ tests' one assertion: CHECK(cond) reports a failed condition with its place and goes
// on, so one run lists every failure; main() ends with `return check_summary();`.
#pragma once

#include <cstdio>

inline int& check_failures() {
  static int n = 0;
  return n;
}

#define CHECK(cond)                                                                  \
  do {                                                                               \
    if (!(cond)) {                                                                   \
      std::fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
      ++check_failures();                                                            \
    }                                                                                \
  } while (0)

// Prints the count of failed checks (if any) and returns the process's exit code.
inline int check_summary() {
  if (check_failures()) std::fprintf(stderr, "%d check(s) failed\n", check_failures());
  return check_failures() ? 1 : 0;
}
