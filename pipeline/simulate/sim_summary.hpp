#pragma once
// What lungmps-simulate reports of a run (simulate.json, tumor_trajectory.csv), as library code:
// per-label motion from the reference positions, the materials the particles carry, and what the
// target_surface loads hold.
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "particles/particle_set.hpp"
#include "solver/simulation.hpp"

namespace lungmps {

// One label's motion from its reference positions: mean and max displacement, SI motion at the
// apex and base (top and bottom tenth of its SI extent, top on the anatomy's superior side `sup`,
// ParticleSet::superior_z), the centroids, and the determinant of the best-fit affine map
// x - c1 = F (X - c0) (least squares), whose volume change is det F - 1. SI units (m).
struct LabelMotion {
  double umean = 0, umax = 0, apex = 0, base = 0, J = 1;  // m, m, m, m, -
  double c0[3] = {0, 0, 0}, c1[3] = {0, 0, 0};            // m
};
LabelMotion label_motion(const solver::Model& m, const solver::State& s, const std::vector<std::size_t>& idx, double sup);

// The particles of each label present (index lists, label order).
std::vector<std::pair<int, std::vector<std::size_t>>> particles_by_label(const ParticleSet& ps);

// Per-label motion summary (label_motion in mm), with the affine volume change and centroid shift.
nlohmann::json motion_summary(const solver::Simulation& sim, const ParticleSet& ps);

// Per scene material: its particles and the range of E and rho they carry (more than one value where
// the material takes its tissue from the CT: bands named material@k).
nlohmann::json material_summary(const solver::Model& m);

// What the target_surface loads hold at the end: null without them.
nlohmann::json target_summary(const solver::Simulation& sim);

// When a target through `legs` phases (TargetSurfaces::via_sdf_mm) reaches each: the first time the
// profile reaches k / legs, k = 1..legs (to 1e-9 s), or NaN when it does not by end_s.
std::vector<double> phase_times(const solver::Profile& profile, std::size_t legs, double end_s);

// A target through phases (lungmps-simulate with several --target-labels `files`): when it reaches
// each and the frame written then (frames come every output.frame_interval_s: a phase between two,
// or one not reached, is named with a warning). `frame_exists(frames/frame_NNNNNN.vtu)`.
nlohmann::json target_phase_rows(const solver::SceneConfig& scene, const std::vector<std::string>& files,
                                 const std::function<bool(const std::string&)>& frame_exists,
                                 const std::function<void(const std::string&)>& warn);

// The dead surface loads whose nodal forces do not balance (net force above 5 % of their
// magnitudes' sum: a one-sided region, open sides) while no constraint holds the body: they drive a
// rigid motion. Each is warned about (naming `scene_file`) and listed.
nlohmann::json unbalanced_loads(const solver::Simulation& sim, const std::string& scene_file,
                                const std::function<void(const std::string&)>& warn);

// The solver's set-up in one log line: formulation and integrator, pairs (and those left out between
// the lungs), omega_max and what it is made of, where its mode is largest, the time step and what
// set it, viscosity, the pair kernels' build.
std::string setup_line(const solver::Simulation& sim);

}  // namespace lungmps
