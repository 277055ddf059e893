#pragma once
// The seeds' calibration (lungmps-simulate --calibrate-to): one factor on every load, found by the
// secant method on the mean SI extent gain of the lungs, which is what a diaphragm load controls
// and what the seeds compare (a nu = 0.46 solid hardly changes volume, so matching the volume would
// drive the load to extremes). Each trial is a whole run; it stops within 0.25 mm or after 7 trials.
#include <functional>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "particles/grid.hpp"
#include "particles/particle_set.hpp"
#include "solver/simulation.hpp"

namespace lungmps {

struct Calibration {
  double load_scale = 1;
  nlohmann::json record;  // the target, each trial's scale and gain, the result
};

// `make` builds a fresh simulation of the run (particles from `particles_file`); `end` (its file `end_file`, for messages) holds the
// lungs (labels 1, 2) at the end state. A relax trial that does not converge in its step limit is
// a NumericalError.
Calibration calibrate_load_scale(const std::function<std::unique_ptr<solver::Simulation>()>& make, const ParticleSet& ps,
                                 const std::string& particles_file, const LabelVolume& end, const std::string& end_file,
                                 const solver::SceneConfig& scene, const std::function<void(const std::string&)>& info);

}  // namespace lungmps
