#pragma once
// Analytic verification cases of docs/solver.md 7 as functions, shared by the validation
// tests (which assert the tolerances at one resolution) and lungmps-study (which runs them
// at several resolutions and plots error against wall time).
#include <array>
#include <cstddef>
#include <nlohmann/json.hpp>
#include <map>
#include <string>
#include <vector>

#include "particles/particle_set.hpp"

namespace lungmps::solver {
class Simulation;
}

namespace lungmps::solver::verify {

// Kelvin-Voigt bar in uniaxial strain, fixed at x = 0, step traction at x = L (solver.md 7d): the series
// solution u(L,t) / u_static = 1 - sum_n 8/((2n-1)^2 pi^2) g_n(t), g'' + (eta k^2/rho) g' + (M k^2/rho) g = 0.
double kv_series(double t, double L, double M, double eta, double rho);

// Equal and opposite end tractions on a bar along x of nx particles: consistent nodal forces over
// the layers within the support of each end (depth 3 dl), or traction times face area on the end
// layer (depth dl; mps_song's default). By symmetry the middle section does not move in x.
nlohmann::json end_tractions(double sigma_pa, double dl_mm, int nx, bool consistent);

// The "formulation" object of a scene by a short name: mps_song, tl_corrected (SVK, Ganzenmueller
// penalty hourglass_alpha), tl_linear (linear stress, no penalty), tl_quadratic (tl_corrected with the
// quadratic gradient correction).
nlohmann::json formulation(const std::string& name, double hourglass_alpha = 0.1);

// Mean x displacement (m) of the particles whose reference x lies in (xlo_mm, xhi_mm).
double mean_ux(const solver::Simulation& sim, double xlo_mm, double xhi_mm);

struct Run {
  std::size_t particles = 0;
  long steps = 0;
  double dt_s = 0, wall_s = 0;
};

// (a) Uniaxial bar, static (dynamic relaxation): E 780 Pa, nu 0.46, 0.1 % strain; cross-section
// 22.5 mm with `across` particles, length about 4.5 times that. Errors are relative: the end
// displacement against sigma L / E, the width change of the middle section (its outermost rows)
// against -nu eps b.
struct BarResult : Run {
  double axial_error = 0, lateral_error = 0;
  bool converged = false;
};
BarResult uniaxial_bar(const std::string& formulation, int across);

// (b) Cantilever free oscillation: a 3-D square beam, L = 0.2 m, H = 0.02 m with `across` particles
// across, clamped over three layers, started with the first-mode velocity profile of the spec; the
// period is twice the first zero crossing of the mean tip displacement, against Euler-Bernoulli
// T = 0.2770 s.
struct CantileverResult : Run {
  double period_s = 0, reference_s = 0, error = 0;
  double energy_drift = 0;  // (kinetic + strain at the end) / (at the start) - 1: no damping, no load
};
// mirror: clamped by mirror_clamp's ghosts, variational (tl_corrected formulations), instead of the fixed layers.
CantileverResult cantilever(const std::string& formulation, int across, const std::string& integrator = "symplectic_euler",
                            bool mirror = false);

// (peer) MphElastic's shipped example (the public Moving Particle Hamiltonian elastic code): a
// free-free bar 0.5 x 0.05 x 0.05 m with `across` particles across (5: its 10 mm spacing, 1,250
// particles), E 1e5 Pa, nu 0.3, rho 1000, started in its first free-free bending mode
// (beta L = 4.7300), symplectic Euler at dt 1e-4 s; the period is twice the first zero crossing of
// the middle section's mean lateral displacement, against Euler-Bernoulli T = 0.4863 s.
// MphElastic reaches +0.54 % on it (measured on this machine).
CantileverResult free_bar(const std::string& formulation, int across);

// Static cross-checks against CalculiX (docs/calculix/static_cases.py writes the
// references: linear static, quadratic elements, the displacement at a few hundred sample nodes):
//   fe_block       a block 50 x 50 x 25 mm of lung tissue (E 780 Pa, nu 0.46), z = 0 clamped (three
//                  layers of fixed particles below it), a shear traction of 0.5 Pa along +x on z = 25 mm;
//                  `across`: particles through the thickness (spacing 25 / across mm)
//   fe_sphere      a sphere of radius 25 mm of lung tissue, its cap above z = 12.5 mm held, 1 Pa outward
//                  traction on the rest; `across`: particles over the diameter (spacing 50 / across mm; 10,
//                  14, 18 put the held plane on a cell face)
//   fe_cantilever  spec 7b's beam clamped at x = 0, gravity 0.1 m/s^2 along -y; `across` as in cantilever()
// Solved by dynamic relaxation; each particle set's displacement is read at the sample points by a
// linear moving least-squares fit over the particles within 2.5 spacings (reference positions).
struct FeSample {
  double x, y, z, ux, uy, uz;  // mm
};
// The samples of a reference file (lines "x y z ux uy uz" in mm, '#' comments); a missing or malformed
// file is an InputError naming it and the line.
std::vector<FeSample> read_fe_reference(const std::string& path);

struct StaticFeResult : Run {
  bool converged = false;
  std::size_t samples = 0;
  double rms_error = 0;             // sqrt(sum |u - u_fe|^2 / sum |u_fe|^2)
  double max_error = 0;             // max |u - u_fe| / max |u_fe|
  double peak_error = 0;            // max |u| / max |u_fe| - 1 (signed: < 0 too stiff)
  double rotation_mrad = 0;         // the rigid rotation in u - u_fe (least squares over the samples)
  double fe_rotation_mrad = 0;      // the same fit of u_fe itself, for scale
  std::vector<FeSample> predicted;  // the samples with this run's displacement
};
// mirror: the clamp (the sphere's held cap too) by mirror_clamp's ghosts instead of fixed layers.
// `reference`: the samples of read_fe_reference.
StaticFeResult static_fe(const std::string& case_name, const std::string& formulation, int across, const std::vector<FeSample>& reference,
                         bool mirror = false);

// The "#: key value" lines of a reference file (docs/calculix/lung_traction.py writes its external
// work, volume and load virial so); a malformed one is an InputError naming the file and line.
std::map<std::string, double> read_fe_values(const std::string& path);

// fe_lung (the lung-shape traction case) on a given particle set, e.g. lungmps-voxelize's of
// the Learn2Reg expiration mask split into its lungs: lung tissue (E 780 Pa, nu 0.46), a uniform
// outward traction `traction_pa` on the surface (surface_radial "normal"), each label's top
// `top_fraction` of its superior extent held (fixed), solved by dynamic relaxation and read at the
// samples of docs/calculix/lung_traction.py's reference (its mesh: one C3D20R per particle cell). A
// sample's displacement is fitted over the particles of its own label (the lungs are separate bodies).
// Each label's largest face-connected body (a particle touching it by an edge or a corner of its
// lattice cell alone left out, as docs/calculix/lung_traction.py leaves its cell out of the mesh: a
// hinge there); `dropped` the number left out.
ParticleSet face_connected_body(const ParticleSet& ps, std::size_t& dropped);

struct LungTractionResult : StaticFeResult {
  std::size_t dropped = 0;                                 // particles off the face-connected bodies (face_connected_body)
  std::map<int, double> label_rotation_mrad;               // the rigid rotation in u - u_fe of each label's samples
  std::map<int, double> label_fe_rotation_mrad;            // ... and of u_fe itself
  double external_work_j = 0;                              // sum f . u of the load at the answer
  double load_virial_j = 0;                                // (1/3) sum f . (X - c): T V for a closed surface's pressure
  double volume_m3 = 0;                                    // sum of the particles' volumes
  std::map<int, std::array<double, 3>> label_free_load_n;  // the net load on each label's free particles (N)
  // Its moment about the centroid of the label's held band (N m): what tilts the lung about its apex.
  std::map<int, std::array<double, 3>> label_free_moment_nm;
};
// mirror: each label's held band as a mirror_clamp (the plane half a spacing below its lowest held
// particle) instead of fixed particles.
LungTractionResult lung_traction(const ParticleSet& ps, const std::string& formulation, const std::vector<FeSample>& reference,
                                 double traction_pa, double top_fraction, bool mirror = false);

}  // namespace lungmps::solver::verify
