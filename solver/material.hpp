#pragma once
// Linear-elastic constants with Kelvin-Voigt viscosity, per label (solver.md 1.2):
//   lambda = E nu / ((1 + nu)(1 - 2 nu)),  mu = E / (2 (1 + nu)),  K = lambda + 2 mu / 3
//   c_p = sqrt((lambda + 2 mu) / rho),  c_s = sqrt(mu / rho)
// The seeds' viscosity kappa (m^2/s) is kinematic: the term is rho kappa Laplacian(v), so the
// dynamic viscosity is eta = rho kappa (solver.md 1.3, item 1).
#include <cmath>
#include <string>

namespace lungmps::solver {

struct Material {
  std::string name;
  double youngs_modulus_pa = 780;
  double poisson_ratio = 0.46;
  double density_kg_m3 = 960;
  double viscosity_m2_s = 0;  // kinematic
  // Tissue from the CT (0: off): each particle's E and rho follow its HU through the tissue fraction
  // f = clamp((HU + 1000) / 1000, 0.02, 1.2) (air -1000 HU: 0, water 0 HU: 1), E_i = E (f_i / f_ref)^p,
  // f_ref the median f of the material's particles (so that its median particle keeps the given E),
  // and rho_i = 1000 f_i kg/m^3, the CT's own density scale (density_kg_m3 is then not used); in bands
  // of 5 % in f; p = ct_stiffness_exponent (2: the open-cell foam law of
  // Gibson & Ashby, Cellular Solids, 1997, E ~ rho^2, which models of lung parenchyma use for its
  // alveolar walls; tissue fraction from HU as in e.g. Simon, Crit Rev Biomed Eng 2000).
  double ct_stiffness_exponent = 0;
  // Particles without HU (a label map voxelized without --ct): refused (false), or the material
  // stays uniform (true: ct_stiffness_without_ct "uniform", for scenes run on CTs and masks alike).
  bool ct_stiffness_optional = false;

  double lambda() const { return youngs_modulus_pa * poisson_ratio / ((1 + poisson_ratio) * (1 - 2 * poisson_ratio)); }
  double mu() const { return youngs_modulus_pa / (2 * (1 + poisson_ratio)); }
  double bulk() const { return lambda() + 2 * mu() / 3; }
  double eta() const { return density_kg_m3 * viscosity_m2_s; }
  double c_p() const { return std::sqrt((lambda() + 2 * mu()) / density_kg_m3); }
  double c_s() const { return std::sqrt(mu() / density_kg_m3); }
};

}  // namespace lungmps::solver
