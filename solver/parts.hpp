#pragma once
// The parts a scene is made of, as the simulation sees them once they are built: loads (forces
// added to the internal ones), constraints (what is prescribed after each drift) and the context
// they are built in. Each registered name (registry.hpp) reads its own keys into a spec (scene.hpp)
// whose build() makes one of these; the simulation calls them through these interfaces only, so a
// new load or constraint is its own file, one registry line and its test.
#include <cstddef>
#include <memory>
#include <string>

#include "particles/grid.hpp"
#include "particles/particle_set.hpp"
#include "solver/model.hpp"
#include "solver/scene.hpp"
#include "solver/state.hpp"

namespace lungmps::solver {

class RegionSelector;
class NodalBasis;
struct PackedTargets;

// What a part's build sees: the particles, the model (constraints mark fixed components in
// model.fixed_mask), the scene, the region test, the consistent nodal forces (computed on first
// use), the caller's target surfaces and displacement field, and where it sits in the scene (for
// messages: "loads[2] (target_surface)").
struct BuildContext {
  const ParticleSet& ps;
  Model& model;
  const SceneConfig& scene;
  const RegionSelector& region;
  NodalBasis& basis;
  const TargetSurfaces* targets;
  const VectorVolume* displacement_mm;
  std::shared_ptr<PackedTargets>& packed;  // target fields, packed once for every target load
  std::string where;
};

class Load {
 public:
  virtual ~Load() = default;
  virtual std::string type() const = 0;
  virtual std::size_t particles() const = 0;
  // f += the load's forces at state s and time t, each scaled by `scale` (calibration).
  virtual void add_forces(const Model& m, const State& s, double t, double scale, Forces& f) const = 0;
  // The power of those forces, sum_i f_i . v_i (W).
  virtual double power(const Model& m, const State& s, double t, double scale) const = 0;
  // A dead surface load: |sum_i f_i| / sum_i |f_i| at full scale (a closed surface under a uniform
  // pressure: about 0); -1 where the question does not apply.
  virtual double net_force_fraction() const { return -1; }
  // A spring-like load's own stiffness: rate[i] += k_i / m_i (1/s^2) at full scale and full profile,
  // k_i the tangent of its force on particle i (target_surface: k |A_i|); the time step's frequency
  // includes it (timestep.hpp). A dead load adds nothing.
  virtual void add_stiffness_rates(const Model& m, std::vector<double>& rate) const { (void)m, (void)rate; }
};

class Constraint {
 public:
  virtual ~Constraint() = default;
  virtual std::string type() const = 0;
  virtual std::size_t particles() const = 0;
  // Particles whose whole motion it prescribes (prescribed_displacement).
  virtual std::size_t prescribed() const { return 0; }
  // After a drift to the new state s at time t: set what the constraint prescribes; the work the
  // last forces f do over the correction is added to `work`, the kinetic energy it removes to
  // `lost`. A constraint that only holds components (fixed) does nothing here: the kick skips
  // them (model.fixed_mask).
  virtual void apply(const Model& m, State& s, double t, const Forces& f, double& work, double& lost) const {
    (void)m, (void)s, (void)t, (void)f, (void)work, (void)lost;
  }
  // After the internal forces, before the loads: a constraint whose particles are functions of
  // others' positions (mirror_clamp's ghosts) hands their forces to those (the chain rule).
  virtual void transfer_forces(Forces& f) const { (void)f; }
};

}  // namespace lungmps::solver
