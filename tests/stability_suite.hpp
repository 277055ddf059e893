#pragma once
// The stiff and extreme cases: each runs stable with its error reported, or is
// refused before it starts, or is stopped with a message naming the limit. Shared by the
// validation test and by `lungmps-bench --stability FILE`, which writes the outcome table.
#include <chrono>
#include <memory>
#include <cmath>
#include <string>
#include <vector>

#include "particles/error.hpp"
#include "solver/simulation.hpp"
#include "solver_fixtures.hpp"

namespace lungmps::test {

struct StabilityCase {
  std::string name;
  std::string outcome;  // stable | refused | stopped
  std::string message;
  double error = NAN;  // relative error of the interior u_r/r against Lame (static cases)
  long steps = 0;
  double wall_s = 0;
  bool finite = true;  // no NaN or Inf in the final state
};

inline StabilityCase run_stability_case(const std::string& name, nlohmann::json scene, double p, double E, double nu,
                                        bool stiff_core = false, double core_factor = 1) {
  using namespace lungmps::solver;
  StabilityCase c;
  c.name = name;
  auto ps = sphere(5, 5.0);
  if (stiff_core)
    for (std::size_t i = 0; i < ps.size(); ++i)
      if (ps.x[i] * ps.x[i] + ps.y[i] * ps.y[i] + ps.z[i] * ps.z[i] <= 2 * 5.0 * 2 * 5.0) ps.label[i] = 4;
  if (stiff_core) {
    auto core = scene["materials"]["lung"];
    core["labels"] = {4};
    core["youngs_modulus_pa"] = E * core_factor;
    scene["materials"]["tumor"] = core;
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::unique_ptr<Simulation> sim_ptr;
  try {
    sim_ptr = std::make_unique<Simulation>(ps, read_scene(scene, name, "."));
    Simulation& sim = *sim_ptr;
    const bool relax = !sim.integrator().advances_time();
    while (relax ? !sim.relax_converged() && sim.state().step < sim.total_steps() : sim.state().t < sim.scene().end_time_s - 1e-12) {
      sim.step();
      if (sim.state().step % 50 == 0) sim.check_state(true);
    }
    sim.check_state(true);
    if (relax && !sim.relax_converged()) throw NumericalError("relax did not converge in " + std::to_string(sim.total_steps()) + " steps");
    const auto& m = sim.model();
    const auto& s = sim.state();
    double sum = 0;
    int n = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      const double R = std::sqrt(m.X[i] * m.X[i] + m.Y[i] * m.Y[i] + m.Z[i] * m.Z[i]);
      if (R < 1e-9 || R > 0.6 * 5 * m.dl || stiff_core) continue;
      sum += ((s.x[i] - m.X[i]) * m.X[i] + (s.y[i] - m.Y[i]) * m.Y[i] + (s.z[i] - m.Z[i]) * m.Z[i]) / (R * R);
      ++n;
    }
    if (n && relax) c.error = sum / n / (p * (1 - 2 * nu) / E) - 1;
    c.outcome = "stable";
  } catch (const UsageError& e) {
    c.outcome = "refused";
    c.message = e.what();
  } catch (const NumericalError& e) {
    c.outcome = "stopped";
    c.message = e.what();
  }
  // The state as the run left it, on every path that built a simulation (a stopped run's too).
  if (sim_ptr) {
    const auto& s = sim_ptr->state();
    c.steps = s.step;
    for (std::size_t i = 0; i < s.x.size(); ++i) c.finite = c.finite && std::isfinite(s.x[i]) && std::isfinite(s.vx[i]);
  }
  c.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return c;
}

inline std::vector<StabilityCase> stability_suite() {
  using nlohmann::json;
  std::vector<StabilityCase> out;
  const double E = 780, p = 1.0;
  auto base = [&](double nu, const std::string& integ, double kappa = 0, double pr = 1.0) {
    return json{{"schema_version", 1},
                {"integrator", {{"type", integ}}},
                {"time", {{"end_s", 0.3}}},
                {"materials", {{"lung", material(E, nu, 960, kappa)}}},
                {"loads", json::array({{{"type", "surface_radial"},
                                        {"traction_pa", pr},
                                        {"profile", integ == "relax" ? "constant" : "smoothstep"},
                                        {"ramp_s", 0.2}}})}};
  };
  for (double nu : {0.30, 0.45, 0.49, 0.499})
    out.push_back(run_stability_case("nu " + std::to_string(nu).substr(0, 5) + ", relax", base(nu, "relax"), p, E, nu));
  for (double f : {1.0, 100.0, 1000.0}) {
    auto sc = base(0.46, "semi_implicit", 0.013);
    sc["time"]["end_s"] = 0.1;  // the stiff core sets dt: 0.1 s keeps the case short
    out.push_back(run_stability_case("stiff core E x" + std::to_string(int(f)) + ", semi_implicit, 0.1 s", sc, p, E, 0.46, true, f));
  }
  out.push_back(run_stability_case("load x10, relax", base(0.46, "relax", 0, 10 * p), 10 * p, E, 0.46));
  out.push_back(run_stability_case("viscosity x100, semi_implicit (implicit)", base(0.46, "semi_implicit", 1.3), p, E, 0.46));
  {
    // Explicit: dt is set by the viscous limit, 1000 times below the elastic one; 5 ms of it.
    auto sc = base(0.46, "symplectic_euler", 1.3);
    sc["time"]["end_s"] = 0.005;
    out.push_back(run_stability_case("viscosity x100, symplectic_euler (explicit), 5 ms", sc, p, E, 0.46));
  }
  {
    // The limit of this set: measured once, then dt at 0.5, 1 and 2 times it.
    solver::Simulation probe(sphere(5, 5.0), solver::read_scene(base(0.46, "symplectic_euler"), "probe", "."));
    const double lim = probe.dt_info().elastic_limit_s;
    for (double k : {0.5, 1.0, 2.0}) {
      auto s = base(0.46, "symplectic_euler");
      s["integrator"]["dt_s"] = k * lim * (k == 1.0 ? 0.999 : 1.0);
      out.push_back(run_stability_case("dt " + std::to_string(k).substr(0, 3) + " x limit, symplectic_euler", s, p, E, 0.46));
    }
  }
  // 50 % compression: an inward traction of about K ln 2 (the sphere would lose half its volume).
  out.push_back(run_stability_case("50 % compression, relax", base(0.46, "relax", 0, -3250 * 0.69), -3250 * 0.69, E, 0.46));
  return out;
}

inline std::string stability_table(const std::vector<StabilityCase>& cs) {
  std::string s = "| case | outcome | error vs Lame | steps | wall (s) | message |\n|---|---|---|---|---|---|\n";
  char buf[1024];
  for (const auto& c : cs) {
    std::snprintf(buf, sizeof buf, "| %s | %s | %s | %ld | %.2f | %s |\n", c.name.c_str(), c.outcome.c_str(),
                  std::isnan(c.error) ? "-" : (std::to_string(100 * c.error).substr(0, 7) + " %").c_str(), c.steps, c.wall_s,
                  c.message.c_str());
    s += buf;
  }
  return s;
}

}  // namespace lungmps::test
