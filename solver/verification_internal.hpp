#pragma once
// What the analytic and the finite-element verification cases share (solver/verification*.cpp only).
#include <array>
#include <chrono>
#include <nlohmann/json.hpp>

#include "solver/simulation.hpp"
#include "solver/verification.hpp"

namespace lungmps::solver::verify::detail {

// A run's size and cost: particles, steps, time step and the wall time since t0.
void fill(Run& r, const Simulation& sim, std::chrono::steady_clock::time_point t0);
// The clamp of the plane n . x = offset_mm (n one of +-e_a, into the body): the layers behind it
// fixed, or ghosts mirroring the body (mirror_clamp).
nlohmann::json clamp(bool mirror, const std::array<double, 3>& n, double offset_mm = 0, bool variational = false);

}  // namespace lungmps::solver::verify::detail
