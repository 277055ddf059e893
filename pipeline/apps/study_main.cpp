// lungmps-study: error against run time of verification cases, real runs and cohorts; the cases
// are library code (pipeline/study_cases).
#include <cmath>

#include "particles/error.hpp"
#include "pipeline/stage/stage.hpp"
#include "pipeline/study/study_cases.hpp"

using namespace lungmps;

int main(int argc, char** argv) {
  StageDef def;
  def.name = "study";
  def.summary = "error against run time of verification cases, real runs and cohorts";
  def.description =
      "Error against run time of a verification case (--case) at several resolutions:\n"
      "  creep_b     the Kelvin-Voigt bar of docs/solver.md 7d case B (lung values) against its series solution;\n"
      "              resolutions: particles along L (default 10,14,20,28); one curve per --integrators\n"
      "  bar         the uniaxial bar of solver.md 7a, static; resolutions: particles across (default 5,9,13,17);\n"
      "              one curve per --formulations and quantity (end displacement, width change)\n"
      "  cantilever  the 3-D beam of solver.md 7b against Euler-Bernoulli; resolutions: particles across (default 6,10,14,20)\n"
      "  free_bar    MphElastic's example, a free-free bar in its first bending mode, against Euler-Bernoulli (the peer: +0.54 %\n"
      "              at 5 across); resolutions: particles across (default 5,10)\n"
      "  fe_block, fe_sphere, fe_cantilever  static cross-checks against CalculiX (docs/calculix/static_cases.py, --reference\n"
      "              FILE: tests/validation/reference/static_*_calculix.txt): a clamped block under shear traction, a sphere\n"
      "              inflated with its cap held, a cantilever under gravity; the displacement at the reference's samples;\n"
      "              resolutions: particles across (default 5,10; the sphere: over its diameter, default 10,14,18)\n"
      "  fe_lung     the lung-shape traction case: the particle set of --particles (e.g. the Learn2Reg expiration\n"
      "              mask split into its lungs) under a uniform outward traction, each lung's top held, against CalculiX on\n"
      "              the same cells (docs/calculix/lung_traction.py, --reference: its CLAMP inner matches held particles,\n"
      "              cells --mirror-clamp); the error, each lung's rigid rotation in it, its free part's net load and moment\n"
      "              against the FE's, the load's work against the FE's and its virial against T V; one run per --formulations\n"
      "  runs        finished workflow runs (--runs, e.g. make study-sample): mean landmark error against the wall time\n"
      "              of voxelize + simulate, one curve per integrator\n"
      "  cohort      finished runs of a cohort (--runs, one folder per patient, e.g. workflow/Snakefile): DIR/cohort.csv and\n"
      "              plots of the landmark error and the tumor's motion per patient\n"
      "Writes DIR/study.csv and DIR/study.svg (and .png).";
  def.options = {
      StageOption::choice(
          "case", "NAME", "the study", "creep_b",
          {"creep_b", "bar", "cantilever", "free_bar", "fe_block", "fe_sphere", "fe_cantilever", "fe_lung", "runs", "cohort"}),
      {"runs", "D1,D2,..", "case runs, cohort: finished make-run folders (voxelize/, simulate/, compare/)", false},
      StageOption::integers("resolutions", "N1,N2,..", "see above", 4, 100000),
      {"integrators", "I1,I2,..", "creep_b: default semi_implicit,symplectic_euler,rk4", false},
      {"formulations", "F1,F2,..", "bar, cantilever, free_bar, fe_*: default mps_song,tl_corrected (also tl_linear, tl_quadratic, tl_cell)",
       false},
      {"reference", "FILE", "fe_*: the CalculiX samples (x y z ux uy uz, mm)", false},
      {"particles", "FILE.vtu", "fe_lung: the particle set (lungmps-voxelize) the reference was made of", false},
      StageOption::flag(
          "mirror-clamp",
          "cantilever (tl_corrected formulations), fe_*: clamp (the sphere's cap too) by mirror_clamp's ghosts instead of fixed layers")};
  def.run = [&](StageContext& ctx) {
    const std::string cs = ctx.text("case");
    if (cs == "fe_lung") {
      run_lung_traction_case(ctx);
      return;
    }
    if (cs == "runs" || cs == "cohort") {
      (cs == "runs" ? run_runs_case : run_cohort_case)(ctx);
      return;
    }
    std::vector<int> res;
    const std::vector<long> def_res = cs == "creep_b"                                                 ? std::vector<long>{10, 14, 20, 28}
                                      : cs == "bar"                                                   ? std::vector<long>{5, 9, 13, 17}
                                      : cs == "free_bar" || cs == "fe_block" || cs == "fe_cantilever" ? std::vector<long>{5, 10}
                                      : cs == "fe_sphere"                                             ? std::vector<long>{10, 14, 18}
                                                                                                      : std::vector<long>{6, 10, 14, 20};
    for (long v : ctx.has("resolutions") ? ctx.integers("resolutions") : def_res) res.push_back(int(v));
    if (cs != "creep_b") {
      run_formulation_case(ctx, cs, res);
      return;
    }
    run_creep_case(ctx, res);
  };
  return run_stage(def, argc, argv);
}
