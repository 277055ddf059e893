#pragma once
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "particles/grid.hpp"
#include "particles/voxelize.hpp"
#include "solver/parts.hpp"

namespace lungmps::solver {

// target_surface: surface particles pulled along the gradient of their label's signed distance
// to the target surface, f_i = -k (d(x_i) - d*_i) |A_i| grad d / |grad d| (tangential sliding is
// free), where d*_i is the value the particle should read: it keeps its depth below the surface.
// With start fields (TargetSurfaces::start_sdf_mm) the field is d = (1 - s) d_start + s d_end, s the
// profile, and d*_i = d_start(X_i), at a constant k; without, d = d_end, d*_i = -depth_i and k is
// ramped by the profile; the distance d - d* saturates at max_pull (if set),
// only where grad d agrees with the particle's own outward normal (within 60 degrees): a particle
// whose closest target point lies sideways (across the heart border, say) is left to elasticity
// instead of being dragged to the wrong part of the surface.

// A signed distance field packed for the pull: per voxel its value (mm) and its gradient (per mm,
// patient frame; central differences), so that one trilinear pass over the eight corners gives both,
// and the gradient is continuous across cell faces. Kept on the index box [lo, hi) of the source
// grid only (the region the pulled particles can reach), 16 bytes per voxel.
struct GradientField {
  ImageGrid grid;
  std::vector<float> v;  // 4 per voxel
  GradientField(const Volume<float>& f, const std::array<long, 3>& lo, const std::array<long, 3>& hi);
  // Inline: the pull evaluates it several times per particle per force evaluation.
  double at(const Vec3d& p_mm, double* grad) const {
    const auto cell = trilinear_cell(grid, p_mm);
    double acc[4] = {0, 0, 0, 0};
    for (int c = 0; c < 8; ++c) {
      const float* o = &v[4 * cell.voxel[c]];
      for (int q = 0; q < 4; ++q) acc[q] += cell.weight[c] * double(o[q]);
    }
    for (int r = 0; r < 3; ++r) grad[r] = acc[1 + r];
    return acc[0];
  }
};

// The target fields of every target_surface load of a simulation, packed once: per label the end
// fields, then the start fields, then each via target's (stable addresses), and the displacement
// field of morph "displacement" (a copy).
struct PackedTargets {
  std::deque<GradientField> fields;
  VectorVolume path;
  std::vector<TargetSurfaces::Affine> alignment;  // morph "affine": each label's map (a copy)
};

// The scene's keys (see the load's entry for each).
struct TargetSurfaceSpec final : LoadSpec {
  double stiffness_pa_per_mm = 0;
  double interface_stiffness_pa_per_mm = 0;  // 0: stiffness_pa_per_mm
  double max_pull_mm = 0;                    // the traction saturates beyond this (0: never)
  double support_exponent = 0;               // |pull| <= face pull x (n_i / n_face)^p (0: no cap)
  double relief_ratio = 0;                   // the pull fades as a pair nears the fold limits (0: off)
  std::string morph = "blend";               // "blend" | "displacement" | "affine"
  std::string open_faces = "free";           // "free" | "aligned"
  std::unique_ptr<Load> build(BuildContext& ctx) const override;
};

class TargetSurfaceLoad final : public Load {
 public:
  std::string type() const override { return "target_surface"; }
  std::size_t particles() const override { return idx.size(); }
  void add_forces(const Model& m, const State& s, double t, double scale, Forces& f) const override;
  double power(const Model& m, const State& s, double t, double scale) const override;
  // k |A_q| / m_q at the profile's largest factor: the pull's tangent (along grad d; the relief and
  // the caps only lower it).
  void add_stiffness_rates(const Model& m, std::vector<double>& rate) const override;
  // |d - d*| (mm) of each particle the pull acts on at state s (the distance still to go).
  void distances_to_go(const State& s, std::vector<double>& out) const;

  std::shared_ptr<const PackedTargets> packed;  // keeps the fields below alive
  const Model* model = nullptr;                 // the simulation's (the relief reads its growth)
  Profile profile;
  double k_pa_per_m = 0;
  std::vector<std::uint32_t> idx;
  std::vector<double> area;                // |A_i| (m^2); an interface particle's times interface / surface stiffness
  std::vector<double> depth;               // the particle's depth below its start surface (m)
  std::vector<const GradientField*> sdf;   // per particle: its label's field
  std::vector<const GradientField*> sdf0;  // per particle: its label's start field (morph only)
  std::vector<double> phi0;                // d_start(X_i) (m, morph only)
  std::size_t n_via = 0;                   // targets passed on the way (TargetSurfaces::via_sdf_mm)
  std::vector<const GradientField*> via;   // per particle and via target: via[q * n_via + m]
  bool morph = false;
  // morph "displacement": the start surface is carried by s u (mm, start grid: x + u(x) is where
  // start point x goes), d = (1 - s^4) d_start(psi_s(x)) + s^4 d_end(x), psi_s the inverse of
  // X -> X + s u(X) (fixed-point iterations); the gradient is taken as (1 - s^4) grad d_start(psi_s)
  // + s^4 grad d_end (the field's own gradient left out). Null: the blend.
  const VectorVolume* path = nullptr;
  // morph "affine": the start surface carried by each label's global map at the profile s (A_s = I
  // + s (A - I), t_s = s t), d = (1 - s) d_start(A_s^-1 (x - c - t_s) + c) + s d_end(x), its gradient
  // (1 - s) A_s^-T grad d_start + s grad d_end: the physics carries only what the map leaves. Per
  // particle its label's map (null: none).
  std::vector<const TargetSurfaces::Affine*> affine;
  // open_faces "aligned": per entry whether it lies on a face the scan cut, and its start position
  // (mm): such a particle is pulled to A_s (X - c) + c + s t (a point, not a surface).
  struct OpenAt {
    bool valid = false;
    Vec3d X{0, 0, 0};
  };
  std::vector<OpenAt> open_at;
  std::size_t open = 0;            // entries on an open face
  double max_pull_m = 0;           // saturation distance (0: none)
  std::vector<double> nx, ny, nz;  // reference outward normal of the particle
  std::size_t interface = 0;       // pulled particles inside the body, on their label's boundary
  // support_exponent p > 0: |f_i| <= k max_pull dl^2 min(1, n_i / n_face)^p (N), n_i the particle's
  // reference number density, n_face the median over the pulled surface particles: no particle is
  // pulled harder than a flat face particle, and one with less support (a corner, a ridge the
  // staircase leaves, whose area vector is large and whose support small) less, so that it is not
  // pulled off the body.
  std::vector<double> max_force_n;
  // relief_ratio r_on > 0 (strain relief): the pull is scaled by a(q) = min(1, a_c, a_s), a_c =
  // (r_min - r_lo) / (r_on - r_lo) with r_min the smallest current / reference length over the
  // particle's pairs and r_lo the scene's min_stretch, a_s = (r_hi - r_max) / (r_hi - 1 / r_on) with
  // r_max the largest and r_hi max_stretch (each clamped to [0, 1]): a particle whose neighbourhood
  // the pull is crushing or tearing lets go before a pair reaches the limit that stops the run.
  // Each pulled particle's neighbours (both directions) in compressed rows with 1 / |r0|^2, in
  // the order of idx; `relief` their a at the last state evaluated (scratch of the const force
  // evaluation). (A reach over the neighbours' pairs too was tried: Learn2Reg 3.5 mm 7.92 mm
  // against 7.86, 2 mm stops at t = 0.32 s against 0.30; not kept.)
  double relief_on = 0, relief_lo = 0, relief_hi = 0;
  std::vector<std::uint64_t> nb_start;
  std::vector<std::uint32_t> nb_index;
  std::vector<float> nb_inv_r02;
  mutable std::vector<double> relief;

 private:
  // The pulls of the last state evaluated: the power at the end of a step and the forces at the
  // start of the next see the same positions, time and scale, so the second reads what the first
  // computed (the same numbers, half the field lookups). Keyed by every input: t, scale and all
  // positions (a pull reads its particle's, the relief its neighbours').
  struct PullCache {
    bool valid = false;
    double t = 0, scale = 0;
    std::vector<double> x, y, z;
    std::vector<double> f;         // 3 per entry
    std::vector<std::uint8_t> on;  // 1 where the pull acts
  };
  mutable PullCache cache_;
  const PullCache& pulls(const State& s, double t, double scale) const;
};

// target_surface loads at a state: how many particles they hold, how many the pull acts on, and
// |d - d*| over those (mm), the distance still to go.
struct TargetResidual {
  std::size_t particles = 0, acting = 0, interface = 0;  // interface: inside the body, on their label's boundary
  double mean_mm = 0, p95_mm = 0, max_mm = 0;
};
TargetResidual target_residual(const std::vector<const TargetSurfaceLoad*>& loads, const State& s);

}  // namespace lungmps::solver
