#pragma once
// Growth: a prescribed change of the tissue's stress-free size (an eigenstrain, as a thermal
// expansion is), set on the model (Model::growth) and measured by every strain the solver takes.
// Each entry is its own file, one line in registry.cpp and its test.
#include "solver/registry.hpp"

namespace lungmps::solver {

GrowthEntry isotropic_growth_entry();
GrowthEntry aligned_growth_entry();

}  // namespace lungmps::solver
