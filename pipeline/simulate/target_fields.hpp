#pragma once
// The target surfaces of a surface-driven run (lungmps-simulate --target-labels), as library code:
// per pulled label, the signed distance (mm) to its pleural surface in the end map, in each phase
// on the way and in the start map (or, without one, the particles' own cells), each computed in
// its label's own box (40 mm about its voxels and particles) and +1e4 mm outside it; the airways'
// distance where the end map has them. The same bits as over the whole grid, in a fraction of the
// set-up.
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "particles/grid.hpp"
#include "particles/particle_set.hpp"
#include "pipeline/simulate/alignment.hpp"
#include "solver/scene.hpp"

namespace lungmps {

struct TargetMaps {
  LabelVolume end;  // the end state (the last phase)
  std::string end_file;
  std::vector<LabelVolume> via;  // the phases before it, in order, on the end grid
  std::vector<std::string> via_files;
  LabelVolume start;  // optional: the map the particles came from (on its own grid)
  std::string start_file;
};

// The labels the scene's target_surface loads pull (a load without labels pulls every label).
std::vector<bool> pulled_labels(const solver::SceneConfig& sc);

// Throws InputError naming the file: a phase or the start map without a label the particles carry
// and the end map has, particles that do not lie in the start map, no label in common.
solver::TargetSurfaces build_target_surfaces(const ParticleSet& ps, const std::vector<bool>& pulled, TargetMaps maps,
                                             const std::function<void(const std::string&)>& info);

// The target label maps of --target-labels (one file, or the phases in order, the last the end;
// the phases before the end resampled onto its grid) and, where given, the start map.
TargetMaps read_target_maps(const std::vector<std::string>& files, const std::string& start_file);

// Each pulled label's global map (lungmps-align's alignment file) onto the targets, in the order of
// targets.labels: InputError naming the file for a label it has no map for. Returns each label's
// translation, rotation, stretches and volume ratio, as simulate.json records them.
nlohmann::json carry_alignment(const std::vector<LabelMap>& maps, const std::string& file, solver::TargetSurfaces& targets,
                               const std::function<void(const std::string&)>& info);

}  // namespace lungmps
