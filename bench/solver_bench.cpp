// lungmps-bench: particle-steps and pair interactions per second for each formulation and
// integrator at about 10 thousand, 100 thousand and 1 million particles, with 1 and 2 threads;
// bytes per particle; the cost of a term the scene leaves out; the seed-size scene end to end.
// Prints a table and writes it as CSV (argument 1, default bench.csv).
#include <omp.h>
#include <malloc.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "particles/proc_status.hpp"
#include "particles/vtu_io.hpp"
#include "stability_suite.hpp"
#include "solver/simulation.hpp"
#include "solver_fixtures.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

double secs(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

json scene_for(const std::string& form, const std::string& integ, double kappa, double alpha) {
  json f = form == "mps_song" ? json{{"type", form}} : json{{"type", form}, {"stress_model", "svk"}, {"hourglass_alpha", alpha}};
  return {{"schema_version", 1},
          {"formulation", f},
          {"integrator", {{"type", integ}}},
          {"time", {{"end_s", 10}}},
          {"materials", {{"lung", test::material(780, 0.46, 960, kappa)}}},
          {"loads", json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0, 0, -9.81}}, {"profile", "constant"}}})}};
}

// Memory of one case, measured rather than counted: the process's resident set before the case is
// built and its peak (VmHWM, reset through /proc/self/clear_refs) and current resident set after
// it ran. Freed memory is handed back first (malloc_trim) and large blocks always come from mmap
// (set in main), so a case does not reuse what an earlier one left in the heap. The figures are the
// solver's whole footprint: model, state, neighbour list, the formulation's per-particle arrays,
// the implicit matrix and the CG vectors; the peak includes the neighbour search of the setup.
struct MemoryProbe {
  long base_kb = 0;
  MemoryProbe() {
    malloc_trim(0);
    std::ofstream("/proc/self/clear_refs") << "5";  // reset the peak resident set to the current one
    base_kb = proc_status_kb("VmRSS");
  }
  // (resident now, peak) minus the resident set at construction, in bytes per particle.
  std::pair<std::size_t, std::size_t> per_particle(std::size_t n) const {
    const long now = proc_status_kb("VmRSS"), peak = proc_status_kb("VmHWM");
    auto per = [&](long kb) { return kb > base_kb ? std::size_t(double(kb - base_kb) * 1024.0 / double(n)) : std::size_t(0); };
    return {per(now), per(peak)};
  }
};

struct Row {
  std::string what;
  std::size_t n;
  int threads;
  double steps_per_s, particle_steps_per_s, pairs_per_s;
  std::size_t bytes, peak_bytes;  // resident and peak bytes per particle (0: not measured)
};

}  // namespace

int main(int argc, char** argv) {
  if (argc > 2 && std::string(argv[1]) == "--stability") {
    // The stiff and extreme cases as a markdown table (docs/stability.md).
    const auto cases = test::stability_suite();
    std::string md =
        "# Stiff and extreme cases\n\nWritten by `build/bin/lungmps-bench --stability docs/stability.md` (`make stability`):\n"
        "a sphere of radius 5 spacings (515 particles, 5 mm, mps_song) under outward traction, Lame error of the\n"
        "interior u_r/r for the static (relax) cases. Each case runs stable, is refused before it starts, or is\n"
        "stopped with a message that names the step and the quantity; no NaN reaches an output.\n\n";
    md += test::stability_table(cases);
    std::ofstream(argv[2]) << md;
    std::printf("%s", md.c_str());
    return 0;
  }
  // lungmps-bench [CSV] [--only TEXT]: --only runs the cases whose name contains TEXT (for example
  // "mps_song semi_implicit" or "seed001"), the whole table otherwise.
  std::string csv = "bench.csv", only;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--only" && a + 1 < argc) only = argv[++a];
    else if (!arg.empty() && arg[0] != '-') csv = arg;
    else {
      std::fprintf(stderr, "lungmps-bench: unknown option %s (usage: lungmps-bench [CSV] [--only TEXT])\n", arg.c_str());
      return 2;
    }
  }
  auto wanted = [&](const std::string& name) { return only.empty() || name.find(only) != std::string::npos; };
  mallopt(M_MMAP_THRESHOLD, 1 << 20);  // large arrays from mmap, returned on free (see MemoryProbe)
  const int maxt = omp_get_max_threads();
  std::vector<Row> rows;
  auto report = [&](const Row& r) {
    rows.push_back(r);
    std::printf("%-46s %9zu %3d %10.1f %12.3e %12.3e %8zu %8zu\n", r.what.c_str(), r.n, r.threads, r.steps_per_s, r.particle_steps_per_s,
                r.pairs_per_s, r.bytes, r.peak_bytes);
    std::fflush(stdout);
  };
  std::printf("%-46s %9s %3s %10s %12s %12s %8s %8s\n", "case", "particles", "thr", "steps/s", "part-steps/s", "pairs/s", "B/part",
              "peak B/p");
  const int sizes[] = {22, 46, 100};  // 10.6 k, 97 k, 1 M particles
  for (int side : sizes) {
    const auto ps = test::block(side, side, side, 5.0);
    for (const char* form : {"mps_song", "tl_corrected"}) {
      for (const char* integ : {"symplectic_euler", "semi_implicit", "rk4"}) {
        if (side == 100 && std::string(integ) == "rk4") continue;
        const double kappa = std::string(integ) == "semi_implicit" ? 0.013 : 0.0;
        const std::string name = std::string(form) + " " + integ + (kappa > 0 ? " +visc" : "");
        if (!wanted(name)) continue;
        const MemoryProbe probe;
        auto t0 = Clock::now();
        Simulation sim(ps, test::scene(scene_for(form, integ, kappa, 0.1)));
        sim.thread_tuner().set_enabled(false);  // the row's thread count, not the tuner's
        const double setup = secs(t0, Clock::now());
        for (int t : {1, maxt}) {
          if (t > 1 && maxt == 1) break;
          omp_set_num_threads(t);
          sim.step();  // warm (the implicit matrix is built on the first step)
          const int steps = side == 100 ? 5 : side == 46 ? 10 : 40;
          auto a = Clock::now();
          for (int k = 0; k < steps; ++k) sim.step();
          const double dt = secs(a, Clock::now());
          const double sps = steps / dt;
          const auto mem = probe.per_particle(sim.model().n);
          report({name, sim.model().n, t, sps, sps * double(sim.model().n),
                  sps * double(sim.model().pairs.pairs()) * (std::string(integ) == "rk4" ? 4 : 1), mem.first, mem.second});
        }
        if (side == 22) std::printf("    (setup incl. neighbour search and omega_max power iteration: %.2f s)\n", setup);
      }
    }
  }
  omp_set_num_threads(maxt);
  // What a scene leaves out costs nothing: the same scene with a term off.
  {
    const auto ps = test::block(46, 46, 46, 5.0);
    auto time_scene = [&](const std::string& label, const nlohmann::json& scene) {
      if (!wanted(label)) return;
      const MemoryProbe probe;
      Simulation sim(ps, test::scene(scene));
      sim.thread_tuner().set_enabled(false);
      sim.step();
      auto a = Clock::now();
      for (int k = 0; k < 10; ++k) sim.step();
      const double sps = 10 / secs(a, Clock::now());
      const auto mem = probe.per_particle(sim.model().n);
      report(
          {label, sim.model().n, maxt, sps, sps * double(sim.model().n), sps * double(sim.model().pairs.pairs()), mem.first, mem.second});
    };
    for (double kappa : {0.0, 0.013})
      time_scene(std::string("mps_song symplectic_euler viscosity ") + (kappa > 0 ? "on" : "off (not built)"),
                 scene_for("mps_song", "symplectic_euler", kappa, 0));
    for (double alpha : {0.0, 0.1})
      time_scene(std::string("tl_corrected hourglass ") + (alpha > 0 ? "alpha 0.1" : "off (no branch)"),
                 scene_for("tl_corrected", "symplectic_euler", 0, alpha));
  }
  // A loaded machine: the same steps with a busy-loop competitor on one core (another process's
  // work, here a thread spinning beside the team), at a small and a mid size: 1 thread, all
  // threads, and the thread tuner (solver/threads.hpp: the team size chosen by measurement).
  // OpenMP teams wait for their slowest member at every barrier: a member that shares its core
  // with the competitor holds the team up for a scheduler slice.
  for (int side : {11, 46}) {
    const std::string name = "mps_song symplectic_euler, loaded machine";
    if (!wanted(name) || maxt == 1) break;
    const auto ps = test::block(side, side, side, 5.0);
    for (bool loaded : {false, true}) {
      std::atomic<bool> stop{false};
      std::thread competitor;
      if (loaded)
        competitor = std::thread([&] {
          volatile double x = 1;
          while (!stop.load(std::memory_order_relaxed)) x = x * 1.0000001 + 1e-9;
        });
      for (int t : {1, maxt, 0}) {          // 0: the tuner, from all threads
        omp_set_num_threads(t ? t : maxt);  // before the set-up: the pair loop's slabs are cut for it
        Simulation sim(ps, test::scene(scene_for("mps_song", "symplectic_euler", 0, 0)));
        sim.thread_tuner().set_enabled(t == 0);
        sim.step();
        int steps = 0;
        auto a = Clock::now();
        while (secs(a, Clock::now()) < (t ? 1.5 : 4.0)) {  // s per row (the tuner's longer: its first probes weigh less)
          sim.step();
          ++steps;
        }
        const double sps = steps / secs(a, Clock::now());
        const auto& tu = sim.thread_tuner();
        report({name + (loaded ? ", one core busy" : ", idle") + (t ? "" : ", tuner"), sim.model().n, t ? t : maxt, sps,
                sps * double(sim.model().n), sps * double(sim.model().pairs.pairs()), 0, 0});
        if (!t)
          std::printf("    (tuner: %ld steps on 1 thread, %ld on %d, %ld switches)\n", tu.steps_on_one(), tu.steps_on_full(), maxt,
                      tu.switches());
      }
      stop = true;
      if (competitor.joinable()) competitor.join();
    }
  }
  omp_set_num_threads(maxt);
  // The seed-size scene end to end: sample_ct at 5 mm with the seed 001 scene.
  if (wanted("seed001 sample_ct 5 mm end to end")) {
    const std::string dir = LUNGMPS_SOURCE_DIR_DEFAULT;
    const std::string cmd = std::string(LUNGMPS_SOURCE_DIR_DEFAULT) + "/build/bin/lungmps-voxelize --labels " + dir +
                            "/sample_ct/exhale_labels.nii.gz --spacing-mm 5 --out /tmp/lungmps-bench-vox --force 2>/dev/null";
    if (std::system(cmd.c_str()) == 0) {
      const auto ps = read_particles_vtu("/tmp/lungmps-bench-vox/particles.vtu");
      const MemoryProbe probe;
      auto a = Clock::now();
      Simulation sim(ps, read_scene_file(dir + "/pipeline/scenes/seed001_inspiration.json"));
      while (sim.state().t < sim.scene().end_time_s - 1e-9) sim.step();
      const double wall = secs(a, Clock::now());
      std::printf("seed-size scene (sample_ct 5 mm, %zu particles, seed 001, 1.3 s): %.1f s wall, %ld steps (target: under 10 s)\n",
                  sim.model().n, wall, sim.state().step);
      const auto mem = probe.per_particle(sim.model().n);
      report({"seed001 sample_ct 5 mm end to end (wall s in steps/s col)", sim.model().n, maxt, wall,
              double(sim.state().step) * double(sim.model().n) / wall, 0, mem.first, mem.second});
    }
  }
  std::ofstream f(csv);
  f << "case,particles,threads,steps_per_s,particle_steps_per_s,pair_interactions_per_s,bytes_per_particle,peak_bytes_per_particle\n";
  for (const auto& r : rows)
    f << r.what << "," << r.n << "," << r.threads << "," << r.steps_per_s << "," << r.particle_steps_per_s << "," << r.pairs_per_s << ","
      << r.bytes << "," << r.peak_bytes << "\n";
  std::printf("written %s\n", csv.c_str());
  return 0;
}
