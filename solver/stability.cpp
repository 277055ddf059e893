// The stability watch (Simulation::check_state): non-finite positions or velocities, and every
// neighbour pair's stretch against the scene's limits, with where it happened and the remedy.
#include <cmath>
#include <cstdio>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/units.hpp"
#include "solver/simulation.hpp"

namespace lungmps::solver {

void Simulation::check_state(bool pairs) {
  const State& s = state_;
  const Model& m = model_;
  for (std::size_t i = 0; i < m.n; ++i) {
    if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || !std::isfinite(s.z[i]) || !std::isfinite(s.vx[i]) || !std::isfinite(s.vy[i]) ||
        !std::isfinite(s.vz[i]))
      throw NumericalError("step " + std::to_string(s.step) + " (t " + format_number(s.t) + " s): particle " + std::to_string(i) +
                           " has a non-finite position or velocity: the run blew up (dt " + format_number(dt_.dt_s) +
                           " s too large for the material, or a load too large)");
  }
  if (!pairs) return;
  PairExtremes ex;
  ex.t = s.t;
  for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
    const double rx = s.x[j] - s.x[i], ry = s.y[j] - s.y[i], rz = s.z[j] - s.z[i];
    const double ax = m.X[j] - m.X[i], ay = m.Y[j] - m.Y[i], az = m.Z[j] - m.Z[i];
    const double ratio = std::sqrt((rx * rx + ry * ry + rz * rz) / (ax * ax + ay * ay + az * az)) / m.pair_growth(i, j, s.t);
    if (ratio < ex.min_ratio) {
      ex.min_ratio = ratio;
      ex.min_i = i;
      ex.min_j = j;
    }
    if (ratio > ex.max_ratio) {
      ex.max_ratio = ratio;
      ex.max_i = i;
      ex.max_j = j;
    }
    if (ratio > scene_.max_stretch || ratio < scene_.min_stretch) {
      // Where it is (reference positions, mm, patient frame: find them in the particle file).
      auto at = [&](std::size_t k) {
        char b[96];
        std::snprintf(b, sizeof b, "(%.1f, %.1f, %.1f) mm", units::si_to_mm(m.X[k]), units::si_to_mm(m.Y[k]), units::si_to_mm(m.Z[k]));
        return std::string(b);
      };
      std::string why = "the load is too large for the material, or the run is unstable";
      if (!targets_.empty())
        why +=
            "; with target_surface, tissue thinner than the distance its surface moves can fold (try a coarser spacing, "
            "relief_ratio 0.8 in the load if it has none, a smaller max_pull_mm, or support_exponent 2: "
            "pipeline/scenes/surface_driven_capped.json)";
      throw NumericalError("step " + std::to_string(s.step) + " (t " + format_number(s.t) + " s): the pair of particles " +
                           std::to_string(i) + " at " + at(i) + " and " + std::to_string(j) + " at " + at(j) + " is " +
                           (ratio > 1 ? "stretched" : "compressed") + " to " + format_number(ratio) + " of its reference length (limit " +
                           format_number(ratio > 1 ? scene_.max_stretch : scene_.min_stretch) + "): " + why);
    }
  });
  extremes_ = ex;
}

}  // namespace lungmps::solver
