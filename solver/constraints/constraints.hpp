#pragma once
// The registry entries of the constraints (one file each; registry.cpp lists them).
#include "solver/registry.hpp"

namespace lungmps::solver {

ConstraintEntry fixed_entry();                    // constraints/fixed.cpp
ConstraintEntry rib_cage_entry();                 // constraints/rib_cage.cpp
ConstraintEntry prescribed_displacement_entry();  // constraints/prescribed_displacement.cpp
ConstraintEntry centroid_path_entry();            // constraints/centroid_path.cpp
ConstraintEntry compression_limit_entry();        // constraints/compression_limit.cpp
ConstraintEntry mirror_clamp_entry();             // constraints/mirror_clamp.cpp

// "<where> applies to no particle" when n is 0.
void check_applies(std::size_t n, const std::string& where);

}  // namespace lungmps::solver
