#pragma once
// The registry entries of the initial conditions (one file each; registry.cpp lists them), and
// what they share: the velocity set on a particle, the components the constraints hold left zero.
#include "solver/parts.hpp"
#include "solver/registry.hpp"

namespace lungmps::solver {

InitialEntry velocity_entry();        // initial/velocity.cpp
InitialEntry rigid_rotation_entry();  // initial/rigid_rotation.cpp
InitialEntry bending_mode_entry();    // initial/bending_mode.cpp

// v_i = v on the free components of particle i (model.fixed_mask).
inline void set_velocity(const Model& m, State& s, std::size_t i, double vx, double vy, double vz) {
  const std::uint8_t fm = m.fixed_mask[i];
  s.vx[i] = (fm & 1) ? 0 : vx;
  s.vy[i] = (fm & 2) ? 0 : vy;
  s.vz[i] = (fm & 4) ? 0 : vz;
}

}  // namespace lungmps::solver
