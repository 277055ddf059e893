#pragma once
// Numbers in messages: the shortest form with `digits` significant digits ("0.00283", "1e+04").
#include <sstream>
#include <string>

namespace lungmps {

inline std::string format_number(double x, int digits = 3) {
  std::ostringstream s;
  s.precision(digits);
  s << x;
  return s.str();
}

}  // namespace lungmps
