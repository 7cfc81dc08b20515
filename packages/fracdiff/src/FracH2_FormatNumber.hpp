// FracH2_FormatNumber.hpp -- shortest round-trip formatting of doubles for error messages.
//
// Messages quote the numbers a user typed ("alpha = 2.5 is outside (0, 2)"), so print the
// shortest decimal that reads back to the same double instead of 17 noisy digits.
#ifndef FRACH2_FORMATNUMBER_HPP
#define FRACH2_FORMATNUMBER_HPP

#include <cstdio>
#include <cstdlib>
#include <string>

namespace frach2 {

/// Shortest "%.*g" representation of v that parses back to v ("0.1", "2.5", "nan", "inf").
inline std::string formatNumber(double v) {
  char buf[40];
  for (int prec = 1; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;  // NaN never compares equal: ends at 17, prints "nan"
  }
  return buf;
}

}  // namespace frach2

#endif
