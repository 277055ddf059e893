#include "pipeline/simulate/calibration.hpp"

#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "particles/units.hpp"
#include "segmentation/metrics.hpp"

namespace lungmps {

Calibration calibrate_load_scale(const std::function<std::unique_ptr<solver::Simulation>()>& make, const ParticleSet& ps,
                                 const std::string& particles_file, const LabelVolume& end, const std::string& end_file,
                                 const solver::SceneConfig& scene, const std::function<void(const std::string&)>& info) {
  using solver::Simulation;
  std::vector<int> lungs;
  for (int l : {label::right_lung, label::left_lung})
    if (std::count(ps.label.begin(), ps.label.end(), std::uint8_t(l))) lungs.push_back(l);
  if (lungs.empty()) throw InputError(particles_file + ": no lung particles (labels 1, 2) to calibrate");
  auto particle_si = [&](const std::vector<double>& z, int l) {
    double lo = 1e300, hi = -1e300;
    for (std::size_t i = 0; i < ps.size(); ++i)
      if (ps.label[i] == l) {
        lo = std::min(lo, z[i]);
        hi = std::max(hi, z[i]);
      }
    return hi - lo;
  };
  double target_gain = 0;
  for (int l : lungs) {
    const auto st = seg::label_stats(end, std::uint8_t(l));
    if (!st.voxels) throw InputError(end_file + ": has no label " + std::to_string(l) + " to calibrate against");
    const double end_si = st.bbox_max_mm[2] - st.bbox_min_mm[2] + end.grid.spacing[2];
    target_gain += (end_si - (particle_si(ps.z, l) + ps.spacing_mm)) / double(lungs.size());
  }
  auto gain_at = [&](double scale) {
    const auto trial_ptr = make();
    Simulation& trial = *trial_ptr;
    trial.set_load_scale(scale);
    // relax does not advance time: it stops when converged, or at its step limit (an error: the
    // trial's answer would be an unconverged state).
    const bool relax = !trial.integrator().advances_time();
    while (trial.state().t < scene.end_time_s - 1e-9 * scene.end_time_s && !trial.relax_converged()) {
      if (relax && trial.state().step >= trial.integrator().step_limit())
        throw NumericalError("--calibrate-to: the relax trial run at load scale " + std::to_string(scale) + " did not converge in " +
                             std::to_string(trial.integrator().step_limit()) + " steps (integrator.max_steps; residual " +
                             std::to_string(trial.residual()) + ", tolerance " + std::to_string(scene.relax_tolerance) + ")");
      trial.step();
    }
    std::vector<double> z(ps.size());
    for (std::size_t i = 0; i < ps.size(); ++i) z[i] = units::si_to_mm(trial.state().z[i]);
    double g = 0;
    for (int l : lungs) g += (particle_si(z, l) - particle_si(ps.z, l)) / double(lungs.size());
    return g;
  };
  nlohmann::json iters = nlohmann::json::array();
  double s0 = 1, g0 = gain_at(s0);
  iters.push_back({{"scale", s0}, {"si_gain_mm", g0}});
  info("calibration: target SI gain " + std::to_string(target_gain) + " mm; scale 1 gives " + std::to_string(g0) + " mm");
  double s1 = g0 != 0 ? s0 * target_gain / g0 : 2, g1 = 0;
  for (int it = 0; it < 6; ++it) {
    s1 = std::clamp(s1, 0.01, 100.0);
    g1 = gain_at(s1);
    iters.push_back({{"scale", s1}, {"si_gain_mm", g1}});
    info("calibration: scale " + std::to_string(s1) + " gives " + std::to_string(g1) + " mm");
    if (std::fabs(g1 - target_gain) < 0.25) break;
    const double next = g1 != g0 ? s1 + (target_gain - g1) * (s1 - s0) / (g1 - g0) : s1 * 1.5;
    s0 = s1;
    g0 = g1;
    s1 = next;
  }
  Calibration c;
  c.load_scale = s1;
  c.record = {{"measure", "mean SI extent gain of the lungs (mm)"},
              {"target_si_gain_mm", target_gain},
              {"iterations", iters},
              {"load_scale", s1},
              {"final_si_gain_mm", g1}};
  return c;
}

}  // namespace lungmps
