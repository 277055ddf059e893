// The target_surface load (see loads/target_surface.hpp for its equation): the pull and the strain
// relief at every step. Its keys and its build from the caller's target fields are in
// target_surface_build.cpp.
#include "solver/loads/target_surface.hpp"

#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/units.hpp"
#include "particles/voxelize.hpp"
#include "solver/loads/loads.hpp"
#include "solver/loads/nodal_load.hpp"

namespace lungmps::solver {
namespace {

// The stiffness of a target load at time t: the profile moves the target (morph) or ramps the
// stiffness (no start fields).
inline double target_stiffness(const TargetSurfaceLoad& tl, double t, double load_scale) {
  return load_scale * (tl.morph ? 1.0 : tl.profile.factor(t)) * tl.k_pa_per_m;
}
// The pull acts where the direction to the target agrees with the particle's own outward normal
// (within 60 degrees); a particle without a normal is pulled regardless.
inline bool target_direction_ok(const TargetSurfaceLoad& tl, std::size_t q, const double* g) {
  const double nn = tl.nx[q] * tl.nx[q] + tl.ny[q] * tl.ny[q] + tl.nz[q] * tl.nz[q];
  return nn < 1e-12 || g[0] * tl.nx[q] + g[1] * tl.ny[q] + g[2] * tl.nz[q] >= 0.5 * std::sqrt(nn);
}
// The strain relief of each pulled particle in state st, from its own pairs (see TargetLoad::relief_on):
// 1 while every pair is within [r_on, 1 / r_on] of its reference length, falling linearly to 0 at
// the stability limits.
void update_relief(const TargetSurfaceLoad& tl, const State& st, double t) {
  const double r_on = tl.relief_on, s_on = 1 / r_on;
  const Model& m = *tl.model;
  const bool grown = m.growth.on();
  for_each_particle(tl.idx.size(), [&](std::size_t q) {
    const auto i = tl.idx[q];
    double lo2 = 1e300, hi2 = 0;
    for (auto e = tl.nb_start[q]; e < tl.nb_start[q + 1]; ++e) {
      const auto j = tl.nb_index[e];
      const double rx = st.x[j] - st.x[i], ry = st.y[j] - st.y[i], rz = st.z[j] - st.z[i];
      double r2 = (rx * rx + ry * ry + rz * rz) * double(tl.nb_inv_r02[e]);
      if (grown) {
        const double c = m.pair_growth(i, j, t);
        r2 /= c * c;
      }
      lo2 = std::min(lo2, r2);
      hi2 = std::max(hi2, r2);
    }
    double a = 1;
    if (hi2 > 0) {
      if (lo2 < r_on * r_on) a = std::min(a, (std::sqrt(lo2) - tl.relief_lo) / (r_on - tl.relief_lo));
      if (hi2 > s_on * s_on) a = std::min(a, (tl.relief_hi - std::sqrt(hi2)) / (tl.relief_hi - s_on));
    }
    tl.relief[q] = std::clamp(a, 0.0, 1.0);
  });
}
// The pull of entry q from the field value d (mm) and gradient g at its position, the value it
// should read (want, mm) and the stiffness k: saturated, capped and relieved (see TargetLoad).
inline bool finish_pull(const TargetSurfaceLoad& tl, std::size_t q, double d, double want, double* g, double k, double* f,
                        double* residual_mm) {
  const double gl = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  if (!(gl > 0)) return false;
  for (int a = 0; a < 3; ++a) g[a] /= gl;
  if (!target_direction_ok(tl, q, g)) return false;
  if (residual_mm) *residual_mm = std::fabs(d - want);
  double gap = units::mm_to_si(d - want);
  if (tl.max_pull_m > 0) gap = std::clamp(gap, -tl.max_pull_m, tl.max_pull_m);
  double c = -k * gap * tl.area[q];
  if (!tl.max_force_n.empty()) c = std::clamp(c, -tl.max_force_n[q], tl.max_force_n[q]);
  if (tl.relief_on > 0) c *= tl.relief[q];  // (update_relief ran on this state)
  for (int a = 0; a < 3; ++a) f[a] = c * g[a];
  return true;
}

// The pull of target load entry q at stiffness k (N): f = -k (d - d*) |A| grad d / |grad d| (see
// TargetLoad), s the load's profile at the time (morph: how far the target has moved; the caller
// evaluates it once for all entries). False where it does not act.
inline bool target_pull(const TargetSurfaceLoad& tl, std::size_t q, const State& st, double s, double k, double* f,
                        double* residual_mm = nullptr) {
  const auto i = tl.idx[q];
  const Vec3d p{units::si_to_mm(st.x[i]), units::si_to_mm(st.y[i]), units::si_to_mm(st.z[i])};
  double g[3];
  double d = tl.sdf[q]->at(p, g);
  double want = -units::si_to_mm(tl.depth[q]);
  if (!tl.open_at.empty() && tl.open_at[q].valid) {
    // A face the scan cut (open): pulled to where its label's global map carries it, A_s (X - c) + c + s t.
    const auto& M = *tl.affine[q];
    const auto& X = tl.open_at[q].X;
    double e[3], len2 = 0;
    for (int a = 0; a < 3; ++a) {
      double y = M.centre[std::size_t(a)] + s * M.t[std::size_t(a)];
      for (int c = 0; c < 3; ++c)
        y += ((a == c ? 1 - s : 0.0) + s * M.A[std::size_t(3 * a + c)]) * (X[std::size_t(c)] - M.centre[std::size_t(c)]);
      e[a] = p[std::size_t(a)] - y;
      len2 += e[a] * e[a];
    }
    const double len = std::sqrt(len2);
    if (residual_mm) *residual_mm = len;
    if (!(len > 1e-12)) {
      f[0] = f[1] = f[2] = 0;
      return true;
    }
    double gap = units::mm_to_si(len);
    if (tl.max_pull_m > 0) gap = std::min(gap, tl.max_pull_m);
    double c = -k * gap * tl.area[q];
    if (!tl.max_force_n.empty()) c = std::clamp(c, -tl.max_force_n[q], tl.max_force_n[q]);
    if (tl.relief_on > 0) c *= tl.relief[q];
    for (int a = 0; a < 3; ++a) f[a] = c * e[a] / len;
    return true;
  }
  if (tl.morph) {
    double g0[3];
    double w = s;
    Vec3d y = p;
    if (!tl.affine.empty()) {
      // y = A_s^-1 (p - c - s t) + c, and the start field's gradient through it: A_s^-T g0.
      const auto& M = *tl.affine[q];
      double As[9];
      for (int r = 0; r < 9; ++r) As[r] = (r % 4 == 0 ? 1 - s : 0.0) + s * M.A[std::size_t(r)];
      const double inv[9] = {As[4] * As[8] - As[5] * As[7], As[2] * As[7] - As[1] * As[8], As[1] * As[5] - As[2] * As[4],
                             As[5] * As[6] - As[3] * As[8], As[0] * As[8] - As[2] * As[6], As[2] * As[3] - As[0] * As[5],
                             As[3] * As[7] - As[4] * As[6], As[1] * As[6] - As[0] * As[7], As[0] * As[4] - As[1] * As[3]};
      const double det = As[0] * inv[0] + As[1] * inv[3] + As[2] * inv[6];
      double r[3];
      for (int a = 0; a < 3; ++a) r[a] = p[std::size_t(a)] - M.centre[std::size_t(a)] - s * M.t[std::size_t(a)];
      for (int a = 0; a < 3; ++a)
        y[std::size_t(a)] = M.centre[std::size_t(a)] + (inv[3 * a] * r[0] + inv[3 * a + 1] * r[1] + inv[3 * a + 2] * r[2]) / det;
      const double d0 = tl.sdf0[q]->at(y, g0);
      const double gt[3] = {(inv[0] * g0[0] + inv[3] * g0[1] + inv[6] * g0[2]) / det,
                            (inv[1] * g0[0] + inv[4] * g0[1] + inv[7] * g0[2]) / det,
                            (inv[2] * g0[0] + inv[5] * g0[1] + inv[8] * g0[2]) / det};
      d = (1 - s) * d0 + s * d;
      for (int a = 0; a < 3; ++a) g[a] = (1 - s) * gt[a] + s * g[a];
      want = units::si_to_mm(tl.phi0[q]);
      return finish_pull(tl, q, d, want, g, k, f, residual_mm);
    }
    if (tl.path) {
      // y = psi_s(p): the start point that s u carries to p.
      for (int it = 0; it < 4; ++it) {
        const auto u = sample_vector(*tl.path, y);
        for (int a = 0; a < 3; ++a) y[std::size_t(a)] = p[std::size_t(a)] - s * u[std::size_t(a)];
      }
      w = s * s * s * s;
    }
    const GradientField* from = tl.sdf0[q];
    if (tl.n_via) {
      // Leg k of the m + 1 from the start through the via targets to the end: its two ends blended.
      const double S = s * double(tl.n_via + 1);
      const std::size_t leg = std::min(std::size_t(std::max(0.0, S)), tl.n_via);
      w = std::clamp(S - double(leg), 0.0, 1.0);
      if (leg > 0) from = tl.via[q * tl.n_via + leg - 1];
      if (leg < tl.n_via) d = tl.via[q * tl.n_via + leg]->at(p, g);
    }
    const double d0 = from->at(y, g0);
    d = (1 - w) * d0 + w * d;
    for (int a = 0; a < 3; ++a) g[a] = (1 - w) * g0[a] + w * g[a];
    want = units::si_to_mm(tl.phi0[q]);
  }
  return finish_pull(tl, q, d, want, g, k, f, residual_mm);
}

}  // namespace

const TargetSurfaceLoad::PullCache& TargetSurfaceLoad::pulls(const State& s, double t, double scale) const {
  PullCache& c = cache_;
  if (c.valid && c.t == t && c.scale == scale && c.x == s.x && c.y == s.y && c.z == s.z) return c;
  const double k = target_stiffness(*this, t, scale);
  c.f.assign(3 * idx.size(), 0.0);
  c.on.assign(idx.size(), 0);
  if (k != 0) {
    if (relief_on > 0) update_relief(*this, s, t);
    const double at = profile.factor(t);
    // Each entry is a different particle: the entries run side by side.
    for_each_particle(idx.size(), [&](std::size_t q) { c.on[q] = target_pull(*this, q, s, at, k, &c.f[3 * q]); });
  }
  c.t = t;
  c.scale = scale;
  c.x = s.x;
  c.y = s.y;
  c.z = s.z;
  c.valid = true;
  return c;
}

void TargetSurfaceLoad::add_forces(const Model&, const State& s, double t, double scale, Forces& f) const {
  const PullCache& c = pulls(s, t, scale);
  for_each_particle(idx.size(), [&](std::size_t q) {
    if (!c.on[q]) return;
    const auto i = idx[q];
    f.fx[i] += c.f[3 * q];
    f.fy[i] += c.f[3 * q + 1];
    f.fz[i] += c.f[3 * q + 2];
  });
}

double TargetSurfaceLoad::power(const Model&, const State& s, double t, double scale) const {
  const PullCache& c = pulls(s, t, scale);
  return sum_over_particles(idx.size(), [&](std::size_t q) {
    if (!c.on[q]) return 0.0;
    const auto i = idx[q];
    return c.f[3 * q] * s.vx[i] + c.f[3 * q + 1] * s.vy[i] + c.f[3 * q + 2] * s.vz[i];
  });
}

void TargetSurfaceLoad::add_stiffness_rates(const Model& m, std::vector<double>& rate) const {
  const double k = (morph ? 1.0 : profile.max_factor()) * k_pa_per_m;
  for (std::size_t q = 0; q < idx.size(); ++q) rate[idx[q]] += k * area[q] / m.mass[idx[q]];
}

void TargetSurfaceLoad::distances_to_go(const State& s, std::vector<double>& out) const {
  if (relief_on > 0) update_relief(*this, s, s.t);
  const double at = profile.factor(s.t);
  for (std::size_t q = 0; q < idx.size(); ++q) {
    double f[3], res = 0;
    if (target_pull(*this, q, s, at, 1.0, f, &res)) out.push_back(res);
  }
}

TargetResidual target_residual(const std::vector<const TargetSurfaceLoad*>& loads, const State& s) {
  TargetResidual r;
  std::vector<double> d;
  for (const auto* tl : loads) {
    r.particles += tl->idx.size();
    r.interface += tl->interface;
    tl->distances_to_go(s, d);
  }
  r.acting = d.size();
  if (d.empty()) return r;
  std::sort(d.begin(), d.end());
  for (double x : d) r.mean_mm += x;
  r.mean_mm /= double(d.size());
  r.p95_mm = d[std::min(d.size() - 1, std::size_t(0.95 * double(d.size())))];
  r.max_mm = d.back();
  return r;
}

}  // namespace lungmps::solver
