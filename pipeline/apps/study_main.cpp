// lungmps-study: error against run time. Runs one verification scene at several resolutions with
// several integrators and writes DIR/study.csv and DIR/study.svg/.png (error against wall time,
// one curve per integrator, points labelled by resolution).
//
// Scene "creep_b": the Kelvin-Voigt bar in uniaxial strain with the lung values of the spec, 7d
// case B (L = 0.05 m, E 780 Pa, nu 0.46, rho 960, eta = 12.48 Pa s: underdamped), step traction;
// the error is the largest |u(L,t)/u_s - series| over t = 5, 10, 20, 40, 80, 160 ms, against the
// series solution. The bar of length 2L with opposite tractions is, by symmetry, the bar fixed at
// its middle (no support boundary layer).
#include <algorithm>
#include <chrono>
#include <cstring>
#include <cmath>
#include <sstream>

#include "particles/error.hpp"
#include "pipeline/atomic_file.hpp"
#include "pipeline/stage.hpp"
#include "pipeline/svg_plot.hpp"
#include "solver/registry.hpp"
#include "solver/simulation.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

namespace {

double kv_series(double t, double L, double M, double eta, double rho) {
  double sum = 0;
  for (int n = 1; n <= 400; ++n) {
    const double k = (2 * n - 1) * M_PI / (2 * L);
    const double b = eta * k * k / rho, c = M * k * k / rho, disc = b * b / 4 - c;
    double g;
    if (disc > 0) {
      const double s = std::sqrt(disc), r1 = -b / 2 + s, r2 = -b / 2 - s;
      g = (-r2 * std::exp(r1 * t) + r1 * std::exp(r2 * t)) / (r1 - r2);
    } else {
      const double w = std::sqrt(-disc);
      g = std::exp(-b / 2 * t) * (std::cos(w * t) + b / (2 * w) * std::sin(w * t));
    }
    sum += 8.0 / ((2 * n - 1) * (2 * n - 1) * M_PI * M_PI) * g;
  }
  return 1 - sum;
}

}  // namespace

int main(int argc, char** argv) {
  StageDef def;
  def.name = "study";
  def.description =
      "Error against run time: the Kelvin-Voigt bar of solver-spec 7d case B (lung values) at several resolutions\n"
      "(--resolutions: particles along L) with several integrators (--integrators), against the series solution.\n"
      "Writes DIR/study.csv and DIR/study.svg (and .png).";
  def.options = {{"resolutions", "N1,N2,..", "particles along L (default 10,14,20,28)", false},
                 {"integrators", "I1,I2,..", "default semi_implicit,symplectic_euler,rk4", false}};
  def.run = [&](StageContext& ctx) {
    std::vector<int> res;
    for (double v : parse_number_list("resolutions", ctx.arg_or("resolutions", "10,14,20,28")))
      if (v >= 4 && v == std::floor(v)) res.push_back(int(v));
      else throw UsageError("--resolutions: " + std::to_string(v) + " is not an integer of at least 4");
    std::vector<std::string> integ;
    {
      std::stringstream ss(ctx.arg_or("integrators", "semi_implicit,symplectic_euler,rk4"));
      std::string s;
      while (std::getline(ss, s, ','))
        if (std::find(integrator_names().begin(), integrator_names().end(), s) == integrator_names().end() || s == "relax")
          throw UsageError("--integrators: '" + s + "' is not a time-accurate integrator (known: semi_implicit, symplectic_euler, velocity_verlet, rk4)");
        else integ.push_back(s);
    }
    const double E = 780, nu = 0.46, rho = 960, eta = 12.48, L = 0.05, sigma = 1.0;
    const double M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu));
    const double times[] = {0.005, 0.010, 0.020, 0.040, 0.080, 0.160};
    std::string csv = "# reference: series solution of solver-spec 7d case B; error = max over t of |u/u_s - series|\n"
                      "integrator,particles_along_L,particles,steps,dt_s,wall_s,error\n";
    std::vector<Series> series;
    const char* cols[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"};
    json table = json::array();
    for (std::size_t ii = 0; ii < integ.size(); ++ii) {
      Series s{integ[ii], {}, {}, cols[ii % 4], false, false, {}};
      for (int n : res) {
        const double dl = L * 1e3 / n;
        const int nx = 2 * n + 1;
        const double xm = n * dl + 0.5 * dl, xend = nx * dl;
        json scene = {{"schema_version", 1},
                      {"formulation", {{"type", "tl_corrected"}, {"stress_model", "linear"}, {"hourglass_alpha", 0}}},
                      {"integrator", {{"type", integ[ii]}}},
                      {"time", {{"end_s", 0.16}}},
                      {"materials", {{"lung", {{"labels", {1}}, {"youngs_modulus_pa", E}, {"poisson_ratio", nu}, {"density_kg_m3", rho},
                                               {"viscosity_m2_s", eta / rho}}}}},
                      {"loads", json::array({{{"type", "surface_traction"}, {"traction_pa", sigma}, {"direction", {1, 0, 0}},
                                              {"box_min_mm", {xend - 3 * dl, -1e3, -1e3}}, {"box_max_mm", {1e3, 1e3, 1e3}}, {"profile", "constant"}},
                                             {{"type", "surface_traction"}, {"traction_pa", sigma}, {"direction", {-1, 0, 0}},
                                              {"box_min_mm", {-1e3, -1e3, -1e3}}, {"box_max_mm", {3 * dl, 1e3, 1e3}}, {"profile", "constant"}}})},
                      {"constraints", json::array({{{"type", "fixed"}, {"components", "yz"}},
                                                   {{"type", "fixed"}, {"components", "x"}, {"box_min_mm", {xm - 0.01 * dl, -1e3, -1e3}},
                                                    {"box_max_mm", {xm + 0.01 * dl, 1e3, 1e3}}}})}};
        const auto ps = lattice_block(nx, 3, 3, dl);
        const auto t0 = std::chrono::steady_clock::now();
        Simulation sim(ps, read_scene(scene, "study", "."));
        const auto& m = sim.model();
        double worst = 0;
        for (double t : times) {
          while (sim.state().t < t - 1e-12) sim.step();
          double u = 0;
          int c = 0;
          for (std::size_t i = 0; i < m.n; ++i)
            if (m.X[i] * 1e3 > xend - dl) { u += sim.state().x[i] - m.X[i]; ++c; }
          const double us = sigma * (n * dl * 1e-3) / M;
          worst = std::max(worst, std::fabs(u / c / us - kv_series(sim.state().t, n * dl * 1e-3, M, eta, rho)));
        }
        const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        char row[256];
        std::snprintf(row, sizeof row, "%s,%d,%zu,%ld,%.6g,%.4f,%.6f\n", integ[ii].c_str(), n, m.n, sim.state().step, sim.dt_info().dt_s, wall, worst);
        csv += row;
        ctx.log.info(std::string(row, std::strlen(row) - 1));
        s.x.push_back(wall);
        s.y.push_back(worst);
        s.point_labels.push_back(std::to_string(n) + " (" + std::to_string(dl).substr(0, 4) + " mm)");
        table.push_back({{"integrator", integ[ii]}, {"particles_along_L", n}, {"particles", m.n}, {"steps", sim.state().step},
                         {"dt_s", sim.dt_info().dt_s}, {"wall_s", wall}, {"error", worst}});
      }
      series.push_back(s);
    }
    write_text_atomic(ctx.output("study.csv"), csv);
    ctx.add_output("study.csv");
    for (const auto& f : write_plot(ctx.out.string(), "study",
                                    line_plot_svg("KV bar (spec 7d case B): error vs wall time; points: particles along L (spacing)", "wall time (s)",
                                                  "max |u/u_s - series|", series)))
      ctx.add_output(f);
    ctx.results = {{"reference", "series solution, solver-spec 7d case B"}, {"runs", table}};
  };
  return run_stage(def, argc, argv);
}
