#pragma once
// The registry entries of the loads (one file each; registry.cpp lists them).
#include "solver/registry.hpp"

namespace lungmps::solver {

LoadEntry surface_radial_entry();    // loads/surface_radial.cpp
LoadEntry bottom_pressure_entry();   // loads/bottom_pressure.cpp
LoadEntry surface_traction_entry();  // loads/surface_traction.cpp
LoadEntry body_force_entry();        // loads/body_force.cpp
LoadEntry target_surface_entry();    // loads/target_surface.cpp

}  // namespace lungmps::solver
