// The time step: the highest frequency of the particle set (measured) and of the lattice, the
// integrator's elastic and viscous limits, the scene's safety factor or dt_s.
#include "solver/timestep.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/units.hpp"
#include "solver/integrators/integrator.hpp"

namespace lungmps::solver {

double measure_omega_max(const Model& m, Formulation& form, State& s, Forces& fo, int iterations, std::size_t* mode_at,
                         const std::vector<double>* load_rate) {
  // Power iteration on M^-1 K (K by a directional difference of the internal force, rotations
  // included), from a fixed pseudo-random start: the highest discrete frequency of this particle
  // set, surfaces and mixed materials included.
  const std::size_t n = m.n;
  const bool rot = form.has_rotation();
  const int dof = rot ? 6 : 3;
  std::vector<double> v(std::size_t(dof) * n);
  std::uint64_t seed = 0x9e3779b97f4a7c15ULL;
  for (auto& a : v) {
    seed ^= seed << 13;
    seed ^= seed >> 7;
    seed ^= seed << 17;
    a = double(seed % 2000001) / 1e6 - 1;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (m.fixed_mask[i] == 7)
      for (int c = 0; c < dof; ++c) v[std::size_t(dof) * i + std::size_t(c)] = 0;
  // Mass-weighted coordinates: dx_i = eps xi_i / sqrt(m_i), dtheta_i = eps xi_i / sqrt(I_i).
  double lam = 0;
  const double eps = 1e-7 * m.dl * std::sqrt(m.mass[0]);
  for (int it = 0; it < iterations; ++it) {
    double nn = 0;
    for (double a : v) nn += a * a;
    nn = std::sqrt(nn);
    if (!(nn > 0)) break;
    for (double& a : v) a /= nn;
    for (std::size_t i = 0; i < n; ++i) {
      const double* w = &v[std::size_t(dof) * i];
      const double cm = eps / std::sqrt(m.mass[i]);
      s.x[i] = m.X[i] + cm * w[0];
      s.y[i] = m.Y[i] + cm * w[1];
      s.z[i] = m.Z[i] + cm * w[2];
      if (rot) {
        const double ci = eps / std::sqrt(m.inertia_of(i));
        const double a = ci * w[3], b = ci * w[4], c = ci * w[5];
        const double q = std::sqrt(1 + 0.25 * (a * a + b * b + c * c));
        s.qw[i] = 1 / q;
        s.qx[i] = 0.5 * a / q;
        s.qy[i] = 0.5 * b / q;
        s.qz[i] = 0.5 * c / q;
      }
    }
    form.forces(s, fo);
    double r = 0;
    for (std::size_t i = 0; i < n; ++i) {
      double* w = &v[std::size_t(dof) * i];
      const double cm = 1 / (eps * std::sqrt(m.mass[i]));
      double k[6] = {-fo.fx[i] * cm, -fo.fy[i] * cm, -fo.fz[i] * cm, 0, 0, 0};
      if (load_rate)
        for (int c = 0; c < 3; ++c) k[c] += (*load_rate)[i] * w[c];
      if (rot) {
        const double ci = 1 / (eps * std::sqrt(m.inertia_of(i)));
        k[3] = -fo.tx[i] * ci;
        k[4] = -fo.ty[i] * ci;
        k[5] = -fo.tz[i] * ci;
      }
      const bool fixed = m.fixed_mask[i] == 7;
      for (int c = 0; c < dof; ++c) {
        r += w[c] * k[c];
        w[c] = fixed ? 0 : k[c];
      }
    }
    lam = r;
  }
  if (mode_at) {
    double top = -1;
    for (std::size_t i = 0; i < n; ++i) {
      double a = 0;
      for (int c = 0; c < dof; ++c) a += v[std::size_t(dof) * i + std::size_t(c)] * v[std::size_t(dof) * i + std::size_t(c)];
      if (a > top) top = a, *mode_at = i;
    }
  }
  s.x = m.X;
  s.y = m.Y;
  s.z = m.Z;
  if (rot) {
    std::fill(s.qw.begin(), s.qw.end(), 1.0);
    for (auto* q : {&s.qx, &s.qy, &s.qz}) std::fill(q->begin(), q->end(), 0.0);
  }
  fo.zero();
  return lam > 0 ? std::sqrt(lam) : 0;
}

std::array<double, 3> omega_mode_at_mm(const Model& m, const TimeStepInfo& dt) {
  const auto i = dt.omega_mode_at;
  return units::si_to_mm(std::array<double, 3>{m.X[i], m.Y[i], m.Z[i]});
}

TimeStepInfo choose_time_step(const Model& model, Formulation& form, const Viscosity* visc, const Integrator& integ,
                              const SceneConfig& scene, State& rest_state, Forces& scratch, const std::vector<double>* load_rate,
                              long& total_steps) {
  TimeStepInfo dt;
  const std::string in = integ.name();
  // The lattice estimate of the formulation and the measured highest frequency of this set, the
  // loads' springs included, with a 10 % margin on the measurement (power iteration approaches it
  // from below).
  dt.omega_lattice = form.omega_max(model);
  dt.omega_measured = measure_omega_max(model, form, rest_state, scratch, model.n > 200000 ? 30 : 60, &dt.omega_mode_at, load_rate);
  if (load_rate && !load_rate->empty()) dt.omega_loads = std::sqrt(*std::max_element(load_rate->begin(), load_rate->end()));
  dt.omega_max = std::max(dt.omega_lattice, 1.1 * dt.omega_measured);
  dt.elastic_limit_s = integ.elastic_factor() / dt.omega_max;
  dt.viscous_limit_s = std::numeric_limits<double>::infinity();
  if (visc && integ.viscous_factor() > 0) dt.viscous_limit_s = integ.viscous_factor() / visc->max_rate();
  const double limit = std::min(dt.elastic_limit_s, dt.viscous_limit_s);
  const std::string which = dt.viscous_limit_s < dt.elastic_limit_s ? "viscous" : "elastic";
  double cp = 0, nu = 0, E = 0;
  for (const auto& m : model.materials)
    if (m.c_p() > cp) {
      cp = m.c_p();
      nu = m.poisson_ratio;
      E = m.youngs_modulus_pa;
    }
  if (scene.dt_s > 0) {
    if (scene.dt_s > limit)
      throw UsageError("integrator.dt_s = " + format_number(scene.dt_s) + " s exceeds the " + which + " limit " + format_number(limit) +
                       " s of " + in +
                       (which == "elastic"
                            ? " set by E " + format_number(E) + " Pa, nu " + format_number(nu) + " (omega_max " +
                                  format_number(dt.omega_max) + " rad/s" + (dt.omega_loads > 0 ? ", the loads' springs included" : "") + ")"
                            : " set by the viscosity"));
    dt.dt_s = scene.dt_s;
    dt.limited_by = "user";
  } else {
    dt.dt_s = scene.safety * limit;
    dt.limited_by = which;
  }
  if (!integ.advances_time()) {
    total_steps = integ.step_limit();
  } else {
    total_steps = std::max(1L, long(std::ceil(scene.end_time_s / dt.dt_s - 1e-9)));
    if (dt.limited_by != "user") dt.dt_s = scene.end_time_s / double(total_steps);
  }
  return dt;
}

}  // namespace lungmps::solver
