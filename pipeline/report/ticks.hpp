#pragma once
// Round axis ticks: steps of 1, 2 or 5 times a power of ten, so that an axis reads 0, 0.2, 0.4 ...
// or -20, -10, 0, 10 instead of raw values, with the labels' decimals the step's.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace lungmps {

struct Ticks {
  double lo = 0, hi = 1, step = 1;  // the axis range, widened to whole steps
  std::vector<double> at;           // lo, lo + step, ..., hi
  int decimals = 0;                 // what a label needs to show the step
  std::string label(double v) const {
    char b[32];
    std::snprintf(b, sizeof b, "%.*f", decimals, std::fabs(v) < 0.5 * step * 1e-9 ? 0.0 : v);
    return b;
  }
};

// About `target` intervals over [lo, hi] (the range widened to the enclosing whole steps; an empty
// range is widened by one either side).
inline Ticks round_ticks(double lo, double hi, int target = 5) {
  Ticks t;
  if (!(hi > lo)) {
    lo -= 1;
    hi += 1;
  }
  const double raw = (hi - lo) / double(target > 0 ? target : 5);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  t.step = (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  t.lo = std::floor(lo / t.step + 1e-9) * t.step;
  t.hi = std::ceil(hi / t.step - 1e-9) * t.step;
  for (double v = t.lo; v <= t.hi + 0.5 * t.step; v += t.step) t.at.push_back(std::round(v / t.step) * t.step);
  t.decimals = std::max(0, int(std::ceil(-std::log10(t.step) - 1e-9)));
  return t;
}

}  // namespace lungmps
