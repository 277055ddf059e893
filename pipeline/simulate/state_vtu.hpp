#pragma once
// A simulation state as a ParaView file: the moved positions (mm, LPS) with id, label,
// displacement_mm, velocity_m_s, pressure_pa and von_mises_pa, and the time (TimeValue).
#include <string>

#include "particles/particle_set.hpp"
#include "solver/simulation.hpp"

namespace lungmps {

void write_state_vtu(const std::string& path, solver::Simulation& sim, const ParticleSet& ps);

}  // namespace lungmps
