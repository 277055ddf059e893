// The cohort on a real SLURM: a single-node cluster of this machine (scripts/slurm-local.sh: munged,
// slurmctld, slurmd with a generated slurm.conf in a scratch folder), the cohort through the slurm
// profile, and a job cancelled under a running workflow.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <regex>
#include <string>
#include <thread>

#include "test_env.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

namespace {

struct Cluster {
  fs::path dir;
  bool up = false;
  std::string start_said;
  explicit Cluster(const fs::path& d) : dir(d) {
    const int rc = test::run((test::source_dir() / "scripts/slurm-local.sh").string() + " start " + dir.string() + " > " +
                             (dir.parent_path() / "slurm-start.txt").string() + " 2>&1");
    start_said = test::slurp(dir.parent_path() / "slurm-start.txt");
    up = rc == 0;
  }
  void stop() const { test::run((test::source_dir() / "scripts/slurm-local.sh").string() + " stop " + dir.string() + " >/dev/null 2>&1"); }
  ~Cluster() { stop(); }
  // CI=true: Snakemake 7's cluster executor then checks its jobs every second instead of every 10 s
  // (its own switch for tests; the profile and what it runs are the same).
  std::string env() const { return "SLURM_CONF=" + (dir / "slurm.conf").string() + " CI=true "; }
};

}  // namespace

// Two phantom patients from their label maps (the aligned drive: split, split_end, align,
// voxelize, simulate, compare) at 10 mm through PROFILE=workflow/profiles/slurm on the cluster: every
// stage a SLURM job (one job log each), the rules asking 4 threads capped at the node's 2 CPUs with a
// line saying so, and the cohort summary written. Then the first patient again at 6 mm (its voxelize,
// simulate and compare run again), whose simulate job is cancelled while it runs (as a time limit, an out-of-memory kill or pre-emption
// would end it): the workflow fails within a minute of the cancel, naming the rule, the patient, the SLURM job and the rule's log. Skipped,
// saying why, where the daemons cannot start (not root, not installed).
TEST(Slurm, ACohortOnARealClusterAndACancelledJobFailsTheWorkflow) {
  const auto dir = test::scratch("slurm");
  Cluster cluster(dir / "cluster");
  if (!cluster.up) GTEST_SKIP() << "no single-node SLURM here: " << cluster.start_said;
  const auto src = test::source_dir().string(), bindir = test::bin_dir().string();
  for (int seed : {2, 4})
    ASSERT_EQ(test::run(bindir + "/lungmps-phantom --seed " + std::to_string(seed) + " --out " +
                        (dir / ("ph" + std::to_string(seed))).string() + " 2>/dev/null"),
              0);
  auto row = [](const std::string& p, const std::string& spacing) {
    return p + "," + p + "/exhale_labels.nii.gz," + p + "/inhale_labels.nii.gz," + p + "/landmarks.csv," + spacing + "\n";
  };
  const std::string header = "patient,labels,end_labels,landmarks,spacing\n";
  test::write_file(dir / "two.csv", header + row("ph2", "10") + row("ph4", "10"));
  test::write_file(dir / "again.csv", header + row("ph2", "6") + row("ph4", "10"));
  auto make = [&](const std::string& table, const fs::path& out) {
    return cluster.env() + "make --no-print-directory -C " + src + " cohort BUILD=" + fs::path(bindir).parent_path().string() +
           " JOBS=2 PROFILE=workflow/profiles/slurm COHORT=" + (dir / table).string() + " COHORT_OUT=" + out.string();
  };

  // 1. The cohort, every stage a SLURM job.
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(test::run(make("two.csv", dir / "out1") + " > " + (dir / "run1.txt").string() + " 2>&1"), 0) << test::slurp(dir / "run1.txt");
  const double run1_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string log1 = test::slurp(dir / "run1.txt");
  const std::string csv = test::slurp(dir / "out1/cohort/cohort.csv");
  std::size_t job_logs = 0;
  for (const auto& f : fs::directory_iterator(dir / "out1/slurm")) job_logs += f.path().extension() == ".out";
  std::printf("slurm: two patients in %.0f s, %zu SLURM jobs\n%s", run1_s, job_logs, csv.c_str());
  EXPECT_NE(csv.find("\nph2,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\nph4,"), std::string::npos) << csv;
  EXPECT_EQ(job_logs, 12u);  // six stages per patient; the summary runs where the workflow does
  EXPECT_NE(log1.find("the partition's largest node has 2 CPUs: register, simulate run on 2 threads (asked 4)"), std::string::npos) << log1;

  // 2. A running job cancelled: the workflow fails at once, naming what failed.
  const std::string cmd =
      make("again.csv", dir / "out1") + " > " + (dir / "run2.txt").string() + " 2>&1; echo $? > " + (dir / "rc2.txt").string();
  std::thread runner([&] { test::run(cmd); });
  std::string jobid;
  for (int i = 0; i < 1500 && jobid.empty(); ++i) {  // up to 5 minutes for simulate to start
    jobid = test::output_of(cluster.env() + "squeue -h -t RUNNING -n lungmps-simulate-ph2 -o %i 2>/dev/null");
    jobid.erase(jobid.find_last_not_of(" \n") + 1);
    if (jobid.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  if (jobid.empty()) {
    runner.join();
    FAIL() << "simulate never ran as a SLURM job:\n" << test::slurp(dir / "run2.txt");
  }
  ASSERT_EQ(test::run(cluster.env() + "scancel " + jobid), 0);
  const auto cancelled = std::chrono::steady_clock::now();
  runner.join();
  const double after_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - cancelled).count();
  const std::string log2 = test::slurp(dir / "run2.txt");
  std::printf("slurm: job %s cancelled; the workflow ended %.1f s later with exit %s", jobid.c_str(), after_s,
              test::slurp(dir / "rc2.txt").c_str());
  EXPECT_NE(test::slurp(dir / "rc2.txt"), "0\n") << log2;
  EXPECT_LT(after_s, 60) << log2;
  EXPECT_NE(log2.find("Error in rule simulate"), std::string::npos) << log2;
  EXPECT_NE(log2.find("patient=ph2"), std::string::npos) << log2;
  EXPECT_NE(log2.find((dir / "out1/ph2/logs/simulate.log").string()), std::string::npos) << log2;
  EXPECT_NE(log2.find("SLURM job " + jobid + " is CANCELLED"), std::string::npos) << log2;
  EXPECT_NE(log2.find("external: " + jobid), std::string::npos) << log2;
  cluster.stop();
  fs::remove_all(dir);
}
