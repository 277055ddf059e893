#pragma once
// A forecast of the stability watch's pair limits: from the most compressed (or stretched) pair at
// two checks, when it would reach its limit at the rate between them, so that a run that is heading
// for a fold says so, where and when, long before the step that stops it.
//
//   g(t) = |ln(ratio(t) / limit)|            the distance to the limit, in log strain
//   t_hit = t1 + g(t1) (t1 - t0) / (g(t0) - g(t1))   when g falls (linear in g)
//
// It warns when the pair is past a quarter of the way in log strain (g(t1) < 3/4 |ln limit|: a
// ratio below min_stretch^(1/4), 0.67 for 0.2, or above max_stretch^(1/4), 1.32 for 3) and t_hit
// lies before the end time and within three intervals t1 - t0 (a linear extrapolation is trusted
// that far; further out the run's own relief or the ramp's end may turn it).
#include <cmath>
#include <limits>

namespace lungmps::solver {

struct FoldForecast {
  bool warn = false;
  double t_hit_s = std::numeric_limits<double>::infinity();  // when the limit would be reached (inf: not heading there)
};

// ratio0 at t0 and ratio1 at t1 > t0 (current over reference length of the worst pair on one side
// of 1); `limit` the stability limit on that side (min_stretch < 1 or max_stretch > 1).
inline FoldForecast forecast_fold(double t0, double ratio0, double t1, double ratio1, double limit, double end_s) {
  FoldForecast f;
  if (!(t1 > t0) || !(ratio0 > 0) || !(ratio1 > 0) || !(limit > 0) || limit == 1) return f;
  const double g0 = std::fabs(std::log(ratio0 / limit)), g1 = std::fabs(std::log(ratio1 / limit));
  // Both on the safe side of the limit and of 1 (a ratio on the other side of 1 is not heading there).
  if ((limit < 1) != (ratio1 < 1)) return f;
  if (!(g1 < g0)) return f;
  f.t_hit_s = t1 + g1 * (t1 - t0) / (g0 - g1);
  f.warn = g1 < 0.75 * std::fabs(std::log(limit)) && f.t_hit_s < end_s && f.t_hit_s < t1 + 3 * (t1 - t0);
  return f;
}

}  // namespace lungmps::solver
