#pragma once
// The registry entries of the integrators (registry.cpp lists them).
#include "solver/registry.hpp"

namespace lungmps::solver {

IntegratorEntry symplectic_euler_entry();  // integrators/symplectic.cpp
IntegratorEntry velocity_verlet_entry();   // integrators/symplectic.cpp
IntegratorEntry semi_implicit_entry();     // integrators/semi_implicit.cpp
IntegratorEntry rk4_entry();               // integrators/rk4.cpp
IntegratorEntry relax_entry();             // integrators/relax.cpp

}  // namespace lungmps::solver
