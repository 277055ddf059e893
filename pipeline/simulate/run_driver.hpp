#pragma once
// The run driver of lungmps-simulate as library code: steps a simulation to its end (relax: to
// convergence), with the frames at output.frame_interval_s (each checked by the stability watch,
// the pairs' fold forecast and the energy watch), the samples at output.marker_interval_s (every
// label's trajectory and the markers), the checkpoints and the progress, through hooks for what
// touches files. RunRecord is what a checkpoint keeps of it, so that a resumed run writes the same
// rows.
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "particles/particle_set.hpp"
#include "solver/simulation.hpp"

namespace lungmps {

struct RunRecord {
  long next_frame = 0;
  long next_marker = 0;
  std::vector<double> frame_times;
  std::vector<std::string> marker_rows, energy_rows, label_rows;
  std::string particles_sha, scene_sha;
  nlohmann::json to_json() const {
    return {{"next_frame", next_frame},   {"next_marker", next_marker}, {"frame_times", frame_times},     {"marker_rows", marker_rows},
            {"energy_rows", energy_rows}, {"label_rows", label_rows},   {"particles_sha", particles_sha}, {"scene_sha", scene_sha}};
  }
  void from_json(const nlohmann::json& j) {
    next_frame = j.at("next_frame");
    next_marker = j.at("next_marker");
    frame_times = j.at("frame_times").get<std::vector<double>>();
    marker_rows = j.at("marker_rows").get<std::vector<std::string>>();
    energy_rows = j.at("energy_rows").get<std::vector<std::string>>();
    label_rows = j.at("label_rows").get<std::vector<std::string>>();
    particles_sha = j.at("particles_sha");
    scene_sha = j.at("scene_sha");
  }
};

struct RunHooks {
  std::function<void(const std::string& frame_path)> write_frame;  // frames/frame_NNNNNN.vtu of the current state
  std::function<void(const std::string& pvd)> write_series;        // series.pvd, after each frame
  std::function<void()> checkpoint;
  std::function<void(double fraction, const std::string& what)> progress;
  std::function<void(const std::string&)> warn, debug;
};

class RunDriver {
 public:
  RunDriver(solver::Simulation& sim, const ParticleSet& ps, RunRecord& rec, RunHooks hooks);
  // To the end: true; stopped at max_steps (>= 0), with a checkpoint: false. Throws the watches'
  // NumericalError, and Error(interrupted) after a checkpoint when a stop was requested (SIGINT).
  bool run(long max_steps = -1);
  double wall_s() const { return wall_s_; }  // stepping only
  long steps() const { return steps_; }
  // The most compressed and stretched pair ratios over the frames.
  double worst_min_ratio() const { return worst_min_; }
  double worst_max_ratio() const { return worst_max_; }
  std::string markers_csv() const;
  std::string trajectories_csv() const;  // tumor_trajectory.csv: every label
  std::string energy_csv() const;
  // simulate.json's results of the finished run: the step, the motion, the energies, the watches'
  // ranges, the speed, the threads, the viscosity solves, the labels and markers.
  nlohmann::json results() const;

 private:
  void frame();
  void sample();
  void watch_pairs();
  solver::Simulation& sim_;
  const ParticleSet& ps_;
  RunRecord& rec_;
  RunHooks hooks_;
  std::vector<std::pair<int, std::vector<std::size_t>>> by_label_;
  std::vector<double> ref_ml_;
  solver::Simulation::PairExtremes prev_;
  double worst_min_ = 1, worst_max_ = 1;
  bool warned_min_ = false, warned_max_ = false;
  double wall_s_ = 0;
  long steps_ = 0;
};

// The ParaView collection of the frames written at `times`.
std::string pvd(const std::vector<double>& times);
// A marker's position (mm): its particles' weighted positions.
Vec3d marker_position_mm(const solver::Simulation& sim, const Marker& mk);

}  // namespace lungmps
