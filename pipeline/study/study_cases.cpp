// lungmps-study's verification cases (pipeline/study/study_cases.hpp; the cases over finished runs are in study_runs.cpp): error against
// run time. Runs one verification case (--case) at several resolutions, one curve per integrator or formulation, and writes DIR/study.csv
// and DIR/study.svg/.png (error against wall time, points labelled by resolution).
//
// Case "bar" (solver.md 7a): the uniaxial bar of solver/verification.hpp, statically (relax); the
// resolution is particles across the section; the errors are the end displacement against
// sigma L / E and the width change of the middle section against -nu eps b; one curve per
// formulation (--formulations, default mps_song,tl_corrected) and quantity.
// Case "cantilever" (solver.md 7b): the 3-D beam of solver/verification.hpp; the resolution is
// particles across the thickness; the error is the first period against Euler-Bernoulli.
//
// Scene "creep_b": the Kelvin-Voigt bar in uniaxial strain with the lung values of the spec, 7d
// case B (L = 0.05 m, E 780 Pa, nu 0.46, rho 960, eta = 12.48 Pa s: underdamped), step traction;
// the error is the largest |u(L,t)/u_s - series| over t = 5, 10, 20, 40, 80, 160 ms, against the
// series solution. The bar of length 2L with opposite tractions is, by symmetry, the bar fixed at
// its middle (no support boundary layer).
#include "pipeline/study/study_cases.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>

#include "particles/config.hpp"
#include "particles/error.hpp"
#include "particles/units.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/report/svg_plot.hpp"
#include "pipeline/study/study_util.hpp"
#include "solver/integrators/integrator.hpp"
#include "solver/registry.hpp"
#include "solver/simulation.hpp"
#include "solver/verification.hpp"

namespace lungmps {

using namespace lungmps::solver;
using nlohmann::json;
namespace fs = std::filesystem;
using namespace lungmps::study;

namespace {

using verify::kv_series;

// DIR/name: a run's displacement at the reference's samples (CSV, mm), for a look beside the reference.
void write_samples(StageContext& ctx, const std::string& what, const std::string& name, const std::vector<verify::FeSample>& predicted) {
  std::string out = "# " + what + ": the reference's samples (mm) and the displacement there\nx_mm,y_mm,z_mm,ux_mm,uy_mm,uz_mm\n";
  for (const auto& q : predicted) {
    char b[200];
    std::snprintf(b, sizeof b, "%.6f,%.6f,%.6f,%.9e,%.9e,%.9e\n", q.x, q.y, q.z, q.ux, q.uy, q.uz);
    out += b;
  }
  write_text_atomic(ctx.output(name), out);
  ctx.add_output(name);
}

// The figures of a static comparison with a finite-element reference, as the study's JSON records them.
json fe_record(const verify::StaticFeResult& r) {
  return {{"particles", r.particles},
          {"steps", r.steps},
          {"wall_s", r.wall_s},
          {"samples", r.samples},
          {"rms_error", r.rms_error},
          {"max_error", r.max_error},
          {"peak_error", r.peak_error},
          {"rotation_mrad", r.rotation_mrad},
          {"fe_rotation_mrad", r.fe_rotation_mrad}};
}

// --formulations (default mps_song,tl_corrected), each checked against the study's names.
std::vector<std::string> formulations_of(const StageContext& ctx) {
  const auto forms = split_names(ctx.arg_or("formulations", "mps_song,tl_corrected"));
  for (const auto& f : forms)
    if (f != "mps_song" && f != "tl_corrected" && f != "tl_linear" && f != "tl_quadratic" && f != "tl_cell")
      throw UsageError("--formulations: '" + f + "' is not known (known: mps_song, tl_corrected, tl_linear, tl_quadratic, tl_cell)");
  return forms;
}

// The verification cases with a formulation axis (bar, cantilever): one run per formulation and
// resolution, each row of the CSV and each point of the plot from `row` (error, extra columns).
}  // namespace

void run_formulation_case(StageContext& ctx, const std::string& cs, const std::vector<int>& res) {
  const auto forms = formulations_of(ctx);
  const bool bar = cs == "bar", fe = cs.rfind("fe_", 0) == 0;
  if (fe && !ctx.has("reference"))
    throw UsageError("--case " + cs + " needs --reference FILE (tests/validation/reference/static_" + cs.substr(3) +
                     "_calculix.txt, made by docs/calculix/static_cases.py)");
  std::string csv =
      fe ? "# reference: CalculiX linear static (docs/calculix/static_cases.py) at the samples of " + ctx.text("reference") +
               "; rms_error = |u - u_fe|_2 / |u_fe|_2, max_error = max |u - u_fe| / max |u_fe|, peak_error = max |u| / max |u_fe| - 1, "
               "rotation_mrad = the rigid rotation in u - u_fe\n"
               "formulation,particles_across,particles,steps,wall_s,rms_error,max_error,peak_error,rotation_mrad,fe_rotation_mrad\n"
      : bar ? "# reference: delta = sigma L / E and db = -nu eps b (docs/solver.md 7a); errors relative\n"
              "formulation,particles_across,particles,steps,wall_s,axial_error,lateral_error\n"
            : std::string(cs == "free_bar"
                              ? "# reference: Euler-Bernoulli free-free first period T = 0.4863 s; peer: MphElastic +0.54 % at 5 across "
                                "(1,250 particles, 6,000 steps, 0.36-0.42 M particle-steps/s); error = T / T_EB - 1\n"
                              : "# reference: Euler-Bernoulli first period T = 0.2770 s (docs/solver.md 7b); error = T / T_EB - 1\n") +
                  "formulation,particles_across,particles,steps,dt_s,wall_s,period_s,error,energy_drift,particle_steps_per_s\n";
  const auto samples_fe = fe ? verify::read_fe_reference(ctx.text("reference")) : std::vector<verify::FeSample>{};
  std::vector<Series> series;
  json table = json::array();
  int colour = 0;
  for (const auto& f : forms) {
    Series ax{f + (bar ? " axial" : ""), {}, {}, kColours[colour++ % 6], false, false, {}};
    Series lat{f + " lateral", {}, {}, kColours[colour++ % 6], false, false, {}};
    for (int n : res) {
      char row[320];
      json rec = {{"formulation", f}, {"particles_across", n}};
      if (fe) {
        const auto r = verify::static_fe(cs, f, n, samples_fe, ctx.has("mirror-clamp"));
        if (!r.converged) throw NumericalError(cs + " " + f + " at " + std::to_string(n) + " across: relaxation did not converge");
        std::snprintf(row, sizeof row, "%s,%d,%zu,%ld,%.3f,%.6f,%.6f,%.6f,%.4f,%.4f\n", f.c_str(), n, r.particles, r.steps, r.wall_s,
                      r.rms_error, r.max_error, r.peak_error, r.rotation_mrad, r.fe_rotation_mrad);
        write_samples(ctx, cs + " " + f + " at " + std::to_string(n) + " across", "samples_" + f + "_" + std::to_string(n) + ".csv",
                      r.predicted);
        ax.x.push_back(r.wall_s);
        ax.y.push_back(r.rms_error);
        rec.update(fe_record(r));
      } else if (bar) {
        const auto r = verify::uniaxial_bar(f, n);
        if (!r.converged) throw NumericalError("bar " + f + " at " + std::to_string(n) + " across: relaxation did not converge");
        std::snprintf(row, sizeof row, "%s,%d,%zu,%ld,%.3f,%.6f,%.6f\n", f.c_str(), n, r.particles, r.steps, r.wall_s, r.axial_error,
                      r.lateral_error);
        ax.x.push_back(r.wall_s);
        ax.y.push_back(std::fabs(r.axial_error));
        lat.x.push_back(r.wall_s);
        lat.y.push_back(std::fabs(r.lateral_error));
        lat.point_labels.push_back(std::to_string(n));
        rec.update({{"particles", r.particles},
                    {"steps", r.steps},
                    {"wall_s", r.wall_s},
                    {"axial_error", r.axial_error},
                    {"lateral_error", r.lateral_error}});
      } else {
        const auto r = cs == "free_bar" ? verify::free_bar(f, n) : verify::cantilever(f, n, "symplectic_euler", ctx.has("mirror-clamp"));
        std::snprintf(row, sizeof row, "%s,%d,%zu,%ld,%.6g,%.3f,%.5f,%.6f,%.2e,%.3e\n", f.c_str(), n, r.particles, r.steps, r.dt_s,
                      r.wall_s, r.period_s, r.error, r.energy_drift, double(r.particles) * double(r.steps) / r.wall_s);
        ax.x.push_back(r.wall_s);
        ax.y.push_back(std::fabs(r.error));
        rec.update({{"particles", r.particles},
                    {"steps", r.steps},
                    {"dt_s", r.dt_s},
                    {"wall_s", r.wall_s},
                    {"period_s", r.period_s},
                    {"error", r.error},
                    {"energy_drift", r.energy_drift}});
      }
      ax.point_labels.push_back(std::to_string(n));
      csv += row;
      ctx.log.info(std::string(row, std::strlen(row) - 1));
      table.push_back(rec);
    }
    series.push_back(ax);
    if (bar) series.push_back(lat);
  }
  if (cs == "free_bar") {
    // The peer's point (measured on this machine, not run here): MphElastic's shipped
    // example, 1,250 particles (5 across), 6,000 steps at 0.36-0.42 M particle-steps/s, +0.54 %.
    const double wall_s = 1250.0 * 6000 / 0.39e6, error = 0.0054;
    series.push_back({"MphElastic (peer)", {wall_s}, {error}, kColours[colour % 6], false, true, {"5"}});
    table.push_back({{"formulation", "MphElastic (peer, measured on this machine, not run here)"},
                     {"particles_across", 5},
                     {"particles", 1250},
                     {"steps", 6000},
                     {"wall_s", wall_s},
                     {"error", error}});
  }
  write_text_atomic(ctx.output("study.csv"), csv);
  ctx.add_output("study.csv");
  const std::string title = fe                 ? cs + " against CalculiX: |u - u_fe|_2 / |u_fe|_2 vs wall time; points: particles across"
                            : bar              ? "Uniaxial bar (solver.md 7a): |error| vs wall time; points: particles across"
                            : cs == "free_bar" ? "Free-free bar (MphElastic's example): |T/T_EB - 1| vs wall time; points: particles across"
                                               : "Cantilever (solver.md 7b): |T/T_EB - 1| vs wall time; points: particles across";
  for (const auto& p : write_plot(ctx.out.string(), "study", line_plot_svg(title, "wall time (s)", "|relative error|", series)))
    ctx.add_output(p);
  ctx.results = {{"case", cs},
                 {"reference", fe                 ? "CalculiX linear static, " + ctx.text("reference")
                               : bar              ? "sigma L / E and -nu eps b, docs/solver.md 7a"
                               : cs == "free_bar" ? "Euler-Bernoulli free-free, T = 0.4863 s"
                                                  : "Euler-Bernoulli, docs/solver.md 7b"},
                 {"runs", table}};
}

// Case "fe_lung" (the lung-shape traction case): the particle set of --particles under a uniform
// outward traction with each label's top held, against docs/calculix/lung_traction.py's reference of
// the same set (its traction and held fraction are the reference's "#:" values); one run per formulation.
void run_lung_traction_case(StageContext& ctx) {
  if (!ctx.has("particles") || !ctx.has("reference"))
    throw UsageError(
        "--case fe_lung needs --particles FILE.vtu (lungmps-voxelize) and --reference FILE (docs/calculix/lung_traction.py of it)");
  const auto forms = formulations_of(ctx);
  const std::string ref_path = ctx.text("reference");
  const auto samples = verify::read_fe_reference(ref_path);
  const auto values = verify::read_fe_values(ref_path);
  for (const char* k : {"traction_pa", "top_fraction", "external_work_j", "volume_m3"})
    if (!values.count(k)) throw InputError(ref_path + ": no '#: " + std::string(k) + "' line (docs/calculix/lung_traction.py writes it)");
  const double T = values.at("traction_pa"), top = values.at("top_fraction"), fe_work = values.at("external_work_j");
  // Which clamp the reference is (lung_traction.py's CLAMP; references without the line hold the
  // cells' every node) and which the particles get: held particles match `inner`, the mirror clamp at
  // the band's faces `cells`; the other pairings differ by a rotation about the apex of their own.
  const bool inner = values.count("clamp_inner") && values.at("clamp_inner") != 0.0, mirror = ctx.has("mirror-clamp");
  const std::string clamp = inner ? "inner" : "cells", particle_clamp = mirror ? "mirror" : "fixed";
  if (inner == mirror)
    ctx.log.warn("fe_lung: the reference's clamp is '" + clamp + "' and the particles' '" + particle_clamp +
                 "': they are not the same clamp (held particles match CLAMP inner, --mirror-clamp matches cells)");
  const ParticleSet ps = read_particles_vtu(ctx.text("particles"));
  ctx.log.info("fe_lung: " + std::to_string(ps.size()) + " particles of " + cell(ps.spacing_mm, "%g") + " mm, " +
               std::to_string(samples.size()) + " samples, traction " + cell(T, "%g") + " Pa, top " + cell(top, "%g") +
               " of each label held (reference clamp " + clamp + ", particles " + particle_clamp + ")");
  std::string csv =
      "# reference: CalculiX linear static of the same cells (docs/calculix/lung_traction.py), " + ref_path + " (" + clamp +
      " clamp; particles " + particle_clamp +
      "); rms_error = |u - u_fe|_2 / |u_fe|_2; rotation_L_mrad = the rigid rotation in u - u_fe of label L's samples; "
      "work_ratio = sum f.u / the FE's external work; virial_ratio = (1/3) sum f.(X - c) / (T V); free_load_ratio = "
      "sum over labels of |the net load on the free particles| / the FE's on its free cells\n"
      "formulation,particles,steps,wall_s,rms_error,max_error,peak_error,rotation_mrad,work_ratio,virial_ratio,free_load_ratio";
  std::vector<int> labels;
  for (auto l : ps.label)
    if (std::find(labels.begin(), labels.end(), int(l)) == labels.end()) labels.push_back(int(l));
  std::sort(labels.begin(), labels.end());
  for (int l : labels) csv += ",rotation_" + std::to_string(l) + "_mrad,fe_rotation_" + std::to_string(l) + "_mrad";
  // The FE's net load on each label's free cells and its moment about the held cells (#:
  // free_load_L_axis_n, free_moment_L_axis_nm; the moment absent from older references: null).
  json fe_free_load = json::object(), fe_free_moment = json::object();
  for (int l : labels) {
    auto vec = [&](const std::string& what, const char* unit) {
      json v = json::array();
      for (const char* axis : {"x", "y", "z"}) {
        const std::string key = what + "_" + std::to_string(l) + "_" + axis + "_" + unit;
        if (!values.count(key)) return json();
        v.push_back(values.at(key));
      }
      return v;
    };
    if (const json F = vec("free_load", "n"); !F.is_null()) fe_free_load[std::to_string(l)] = F;
    if (const json M = vec("free_moment", "nm"); !M.is_null()) fe_free_moment[std::to_string(l)] = M;
  }
  csv += "\n";
  Series pts{"formulations", {}, {}, kColours[0], false, false, {}};
  json table = json::array();
  for (const auto& f : forms) {
    const auto r = verify::lung_traction(ps, f, samples, T, top, ctx.has("mirror-clamp"));
    if (!r.converged) throw NumericalError("fe_lung " + f + ": relaxation did not converge");
    const double work_ratio = r.external_work_j / fe_work, virial_ratio = r.load_virial_j / (T * r.volume_m3);
    // The net load on each label's free part against the FE's: a consistent load spread over the
    // near-surface layers crosses the boundary of a thin held band.
    double free_model = 0, free_fe = 0;
    for (const auto& [l, F] : r.label_free_load_n)
      if (fe_free_load.contains(std::to_string(l))) {
        const std::array<double, 3> G = fe_free_load[std::to_string(l)];
        free_model += std::hypot(F[0], F[1], F[2]);
        free_fe += std::hypot(G[0], G[1], G[2]);
      }
    const double free_ratio = free_fe > 0 ? free_model / free_fe : std::nan("");
    char row[400];
    std::snprintf(row, sizeof row, "%s,%zu,%ld,%.3f,%.6f,%.6f,%.6f,%.4f,%.5f,%.5f,%.4f", f.c_str(), r.particles, r.steps, r.wall_s,
                  r.rms_error, r.max_error, r.peak_error, r.rotation_mrad, work_ratio, virial_ratio, free_ratio);
    std::string line = row;
    json rot = json::object(), fe_rot = json::object(), free_load = json::object();
    json free_moment = json::object();
    for (const auto& [l, F] : r.label_free_load_n) free_load[std::to_string(l)] = F;
    for (const auto& [l, M] : r.label_free_moment_nm) free_moment[std::to_string(l)] = M;
    for (int l : labels) {
      const double a = r.label_rotation_mrad.count(l) ? r.label_rotation_mrad.at(l) : std::nan("");
      const double b = r.label_fe_rotation_mrad.count(l) ? r.label_fe_rotation_mrad.at(l) : std::nan("");
      line += "," + cell(a, "%.4f") + "," + cell(b, "%.4f");
      rot[std::to_string(l)] = a;
      fe_rot[std::to_string(l)] = b;
    }
    csv += line + "\n";
    if (r.dropped) ctx.log.info("fe_lung " + f + ": " + std::to_string(r.dropped) + " particles off the face-connected bodies left out");
    ctx.log.info(line);
    write_samples(ctx, "fe_lung " + f, "samples_" + f + ".csv", r.predicted);
    pts.x.push_back(r.wall_s);
    pts.y.push_back(r.rms_error);
    pts.point_labels.push_back(f);
    json rec = fe_record(r);
    rec.update({{"formulation", f},
                {"dropped_particles", r.dropped},
                {"label_rotation_mrad", rot},
                {"label_fe_rotation_mrad", fe_rot},
                {"label_free_load_n", free_load},
                {"label_free_moment_nm", free_moment},
                {"fe_label_free_load_n", fe_free_load},
                {"fe_label_free_moment_nm", fe_free_moment},
                {"free_load_ratio", free_ratio},
                {"external_work_j", r.external_work_j},
                {"fe_external_work_j", fe_work},
                {"load_virial_j", r.load_virial_j},
                {"traction_times_volume_j", T * r.volume_m3}});
    table.push_back(rec);
  }
  write_text_atomic(ctx.output("study.csv"), csv);
  ctx.add_output("study.csv");
  for (const auto& p :
       write_plot(ctx.out.string(), "study",
                  line_plot_svg("Lung-shape traction against CalculiX: |u - u_fe|_2 / |u_fe|_2 vs wall time; points: formulations",
                                "wall time (s)", "|relative error|", {pts})))
    ctx.add_output(p);
  ctx.results = {{"case", "fe_lung"},
                 {"reference", "CalculiX linear static, " + ref_path},
                 {"reference_clamp", clamp},
                 {"particle_clamp", particle_clamp},
                 {"runs", table}};
}

void run_creep_case(StageContext& ctx, const std::vector<int>& res) {
  std::vector<std::string> integ;
  {
    std::stringstream ss(ctx.arg_or("integrators", "semi_implicit,symplectic_euler,rk4"));
    std::vector<std::string> accurate;  // the registry's integrators that advance time
    for (const auto& e : solver::integrators())
      if (e.make(solver::SceneConfig{})->advances_time()) accurate.push_back(e.name);
    std::string s;
    while (std::getline(ss, s, ','))
      if (std::find(accurate.begin(), accurate.end(), s) == accurate.end())
        throw UsageError("--integrators: '" + s + "' is not a time-accurate integrator (known: " + solver::join_names(accurate) + ")");
      else integ.push_back(s);
  }
  const double E = 780, nu = 0.46, rho = 960, eta = 12.48, L = 0.05, sigma = 1.0;
  const double M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu));
  const double times[] = {0.005, 0.010, 0.020, 0.040, 0.080, 0.160};
  std::string csv =
      "# reference: series solution of docs/solver.md 7d case B; error = max over t of |u/u_s - series|\n"
      "integrator,particles_along_L,particles,steps,dt_s,wall_s,error\n";
  std::vector<Series> series;
  json table = json::array();
  for (std::size_t ii = 0; ii < integ.size(); ++ii) {
    Series s{integ[ii], {}, {}, kColours[ii % 6], false, false, {}};
    for (int n : res) {
      const double dl = units::si_to_mm(L) / n;
      const int nx = 2 * n + 1;
      const double xm = n * dl + 0.5 * dl, xend = nx * dl;
      json scene = {
          {"schema_version", 1},
          {"formulation", verify::formulation("tl_linear")},
          {"integrator", {{"type", integ[ii]}}},
          {"time", {{"end_s", 0.16}}},
          {"materials",
           {{"lung",
             {{"labels", {1}}, {"youngs_modulus_pa", E}, {"poisson_ratio", nu}, {"density_kg_m3", rho}, {"viscosity_m2_s", eta / rho}}}}},
          {"loads", verify::end_tractions(sigma, dl, nx, true)},
          {"constraints", json::array({{{"type", "fixed"}, {"components", "yz"}},
                                       {{"type", "fixed"},
                                        {"components", "x"},
                                        {"box_min_mm", {xm - 0.01 * dl, -1e3, -1e3}},
                                        {"box_max_mm", {xm + 0.01 * dl, 1e3, 1e3}}}})}};
      const auto ps = lattice_block(nx, 3, 3, dl);
      const auto t0 = std::chrono::steady_clock::now();
      Simulation sim(ps, read_scene(scene, "study", "."));
      const auto& m = sim.model();
      double worst = 0;
      for (double t : times) {
        while (sim.state().t < t - 1e-12) sim.step();
        const double u = verify::mean_ux(sim, xend - dl, 1e9);
        const double us = sigma * units::mm_to_si(n * dl) / M;
        worst = std::max(worst, std::fabs(u / us - kv_series(sim.state().t, units::mm_to_si(n * dl), M, eta, rho)));
      }
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      char row[256];
      std::snprintf(row, sizeof row, "%s,%d,%zu,%ld,%.6g,%.4f,%.6f\n", integ[ii].c_str(), n, m.n, sim.state().step, sim.dt_info().dt_s,
                    wall, worst);
      csv += row;
      ctx.log.info(std::string(row, std::strlen(row) - 1));
      s.x.push_back(wall);
      s.y.push_back(worst);
      s.point_labels.push_back(std::to_string(n) + " (" + std::to_string(dl).substr(0, 4) + " mm)");
      table.push_back({{"integrator", integ[ii]},
                       {"particles_along_L", n},
                       {"particles", m.n},
                       {"steps", sim.state().step},
                       {"dt_s", sim.dt_info().dt_s},
                       {"wall_s", wall},
                       {"error", worst}});
    }
    series.push_back(s);
  }
  write_text_atomic(ctx.output("study.csv"), csv);
  ctx.add_output("study.csv");
  for (const auto& f : write_plot(ctx.out.string(), "study",
                                  line_plot_svg("KV bar (solver.md 7d case B): error vs wall time; points: particles along L (spacing)",
                                                "wall time (s)", "max |u/u_s - series|", series)))
    ctx.add_output(f);
  ctx.results = {{"reference", "series solution, docs/solver.md 7d case B"}, {"runs", table}};
}

}  // namespace lungmps
