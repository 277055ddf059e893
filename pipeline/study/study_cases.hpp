#pragma once
// The cases of lungmps-study (error against run time), as library code: each runs its case, writes
// DIR/study.csv (or cohort.csv) and its plots through the stage context and sets the results.
#include <string>
#include <vector>

#include "pipeline/stage/stage.hpp"

namespace lungmps {

// creep_b: the Kelvin-Voigt bar of docs/solver.md 7d case B (lung values) against its series solution,
// one curve per --integrators (the registry's time-accurate ones), resolutions: particles along L.
void run_creep_case(StageContext& ctx, const std::vector<int>& resolutions);
// bar, cantilever, free_bar: one curve per --formulations; resolutions: particles across.
void run_formulation_case(StageContext& ctx, const std::string& name, const std::vector<int>& resolutions);
// fe_lung: the lung-shape traction case on --particles against --reference (CalculiX).
void run_lung_traction_case(StageContext& ctx);
// runs: finished workflow runs (--runs): mean landmark error against wall time, one curve per integrator.
void run_runs_case(StageContext& ctx);
// cohort: finished runs of a cohort (--runs, one folder per patient): cohort.csv and plots.
void run_cohort_case(StageContext& ctx);

}  // namespace lungmps
