// The cohort workflow end to end (workflow/Snakefile through `make cohort`): three phantom patients
// of different sizes and tumor places (lungmps-phantom --seed); a second run does nothing; touching
// one patient's input re-runs its stages only; the SLURM profile's dry run lists the cluster jobs
// with their threads and memory. (DIR-Lab case 1 as a fourth patient adds about 100 s here, its
// registration on one thread; it runs through the same make command lines in
// SimulateStage.DirLabCase1FromTwoCtsRegistrationDriven, and in a cohort by hand: README, Cohorts.)
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "test_env.hpp"

namespace fs = std::filesystem;
using namespace lungmps;

namespace {

// cohort.csv's data rows as patient -> {column -> cell}.
std::map<std::string, std::map<std::string, std::string>> read_cohort_csv(const fs::path& p) {
  std::ifstream f(p);
  std::string line;
  std::vector<std::string> header;
  std::map<std::string, std::map<std::string, std::string>> rows;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    if (line.back() == ',') cells.push_back("");
    if (header.empty()) {
      header = cells;
      continue;
    }
    auto& r = rows[cells[0]];
    for (std::size_t i = 0; i < header.size() && i < cells.size(); ++i) r[header[i]] = cells[i];
  }
  return rows;
}

double cell(const std::map<std::string, std::string>& row, const std::string& key) {
  const auto it = row.find(key);
  return it == row.end() || it->second.empty() ? std::nan("") : std::stod(it->second);
}

std::int64_t mtime_ns(const fs::path& p) {
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) return -1;
  return std::int64_t(st.st_mtim.tv_sec) * 1000000000LL + st.st_mtim.tv_nsec;
}

}  // namespace

TEST(Cohort, TwoPhantomsOnSnakemakeRerunOnlyWhatChanged) {
  ASSERT_EQ(test::run("command -v snakemake >/dev/null"), 0) << "snakemake is not installed (scripts/install-deps.sh installs it)";
  const auto dir = test::scratch("cohort");
  const auto src = test::source_dir().string(), bindir = test::bin_dir().string();
  // Two patients: seeds 1 and 7 give anatomy scales 0.976 and 0.946 and tumors in the right lung and
  // the left.
  std::string table = "# lungmps cohort test\npatient,ct,end_ct,landmarks,compare_labels,spacing,drive\n";
  for (int seed : {1, 7}) {
    const std::string p = "ph" + std::to_string(seed);
    ASSERT_EQ(test::run(bindir + "/lungmps-phantom --seed " + std::to_string(seed) + " --out " + (dir / p).string() + " 2>/dev/null"), 0);
    table +=
        p + "," + p + "/exhale_ct.nii.gz," + p + "/inhale_ct.nii.gz," + p + "/landmarks.csv," + p + "/inhale_labels.nii.gz,7,surface\n";
  }
  test::write_file(dir / "cohort.csv", table);
  const fs::path out = dir / "out";
  const std::string make = "make --no-print-directory -C " + src + " cohort BUILD=" + fs::path(bindir).parent_path().string() +
                           " JOBS=2 COHORT=" + (dir / "cohort.csv").string() + " COHORT_OUT=" + out.string();

  // 1. The whole cohort on two cores.
  ASSERT_EQ(test::run(make + " > " + (dir / "run1.txt").string() + " 2>&1"), 0) << test::slurp(dir / "run1.txt");
  const auto rows = read_cohort_csv(out / "cohort/cohort.csv");
  ASSERT_EQ(rows.size(), 2u) << test::slurp(out / "cohort/cohort.csv");
  for (const char* p : {"ph1", "ph7"}) {
    const auto& r = rows.at(p);
    std::printf("%s: landmark error %.3f mm (no motion %.3f), tumor moved %.2f mm (end CT %.2f), centroid error %.3f mm, %.1f s, %.0f MB\n",
                p, cell(r, "landmark_error_mm"), cell(r, "no_motion_mm"), cell(r, "tumor_motion_simulated_mm"),
                cell(r, "tumor_motion_end_mm"), cell(r, "tumor_centroid_error_mm"), cell(r, "wall_s"), cell(r, "peak_mb"));
    // sample_ct's bars at 7 mm (docs/study.md: 2.05 mm), for patients the project never tuned on.
    EXPECT_LT(cell(r, "landmark_error_mm"), 2.5) << p;
    EXPECT_LT(cell(r, "landmark_error_mm"), 0.2 * cell(r, "no_motion_mm")) << p;
    EXPECT_LT(cell(r, "tumor_centroid_error_mm"), 1.5) << p;
    EXPECT_GT(cell(r, "dice_right"), 0.97) << p;
    EXPECT_GT(cell(r, "dice_left"), 0.96) << p;
  }
  // The two patients differ: tumor motion 9-18 mm (a tumor near the apex moves least).
  EXPECT_GT(cell(rows.at("ph1"), "tumor_motion_end_mm") - cell(rows.at("ph7"), "tumor_motion_end_mm"), 5.0);
  for (const char* plot : {"cohort_landmarks.svg", "cohort_tumor.svg"}) EXPECT_TRUE(fs::exists(out / "cohort" / plot)) << plot;

  // 2. Nothing changed: nothing runs.
  ASSERT_EQ(test::run(make + " > " + (dir / "run2.txt").string() + " 2>&1"), 0) << test::slurp(dir / "run2.txt");
  EXPECT_NE(test::slurp(dir / "run2.txt").find("Nothing to be done"), std::string::npos) << test::slurp(dir / "run2.txt");

  // 3. One patient's end CT touched: its end segmentation and what follows run, nobody else's.
  std::map<std::string, std::int64_t> before;
  for (const char* p : {"ph1", "ph7"}) before[p] = mtime_ns(out / p / "compare/compare.json");
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_EQ(test::run("touch " + (dir / "ph7/inhale_ct.nii.gz").string()), 0);
  ASSERT_EQ(test::run(make + " > " + (dir / "run3.txt").string() + " 2>&1"), 0) << test::slurp(dir / "run3.txt");
  const std::string log3 = test::slurp(dir / "run3.txt");
  std::set<std::string> patients, rules;
  const std::regex wc("wildcards: patient=([A-Za-z0-9_.-]+)"), rule("\\n(?:local)?rule ([a-z_]+):");
  for (std::sregex_iterator it(log3.begin(), log3.end(), wc), e; it != e; ++it) patients.insert((*it)[1]);
  for (std::sregex_iterator it(log3.begin(), log3.end(), rule), e; it != e; ++it) rules.insert((*it)[1]);
  EXPECT_EQ(patients, (std::set<std::string>{"ph7"})) << log3;
  EXPECT_EQ(rules, (std::set<std::string>{"segment_end", "simulate", "compare", "cohort_summary", "all"})) << log3;
  EXPECT_EQ(mtime_ns(out / "ph1/compare/compare.json"), before["ph1"]);
  EXPECT_GT(mtime_ns(out / "ph7/compare/compare.json"), before["ph7"]);

  // 4. The cluster: the SLURM profile's dry run lists every stage job with its threads and memory.
  const fs::path out2 = dir / "slurm";
  ASSERT_EQ(test::run(make + " COHORT_OUT=" + out2.string() + " PROFILE=workflow/profiles/slurm SNAKEMAKE_ARGS=--dry-run > " +
                      (dir / "slurm.txt").string() + " 2>&1"),
            0)
      << test::slurp(dir / "slurm.txt");
  const std::string dry = test::slurp(dir / "slurm.txt");
  const std::regex sim_job("rule simulate:[^]*?threads: 4\\n\\s+resources: mem_mb=(\\d+)");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(dry, m, sim_job)) << dry;
  EXPECT_GE(std::stoi(m[1]), 200);
  const std::regex stats("\\nsimulate\\s+(\\d+)\\s+4\\s+4\\n");
  ASSERT_TRUE(std::regex_search(dry, m, stats)) << dry;
  EXPECT_EQ(std::stoi(m[1]), 2);
  EXPECT_FALSE(fs::exists(out2 / "ph1/simulate")) << "a dry run wrote results";
  fs::remove_all(dir);
}

// A cohort table with an unknown column, or a patient the workflow cannot run, is refused before
// anything runs, naming the table and what is wrong.
TEST(Cohort, BadTablesAreRefusedNamingTheColumnOrPatient) {
  const auto dir = test::scratch("cohort-bad");
  const std::string make = "make --no-print-directory -C " + test::source_dir().string() +
                           " cohort BUILD=" + test::bin_dir().parent_path().string() + " COHORT_OUT=" + (dir / "out").string() + " COHORT=";
  test::write_file(dir / "a.csv", "patient,ct,end_cts\np1,a.nii.gz,b.nii.gz\n");
  test::write_file(dir / "b.csv", "patient,end_ct\np1,b.nii.gz\n");
  test::write_file(dir / "c.csv", "patient,ct\np1,a.nii.gz\np1,b.nii.gz\n");
  const std::pair<const char*, const char*> cases[] = {{"a.csv", "column 'end_cts' is not known"},
                                                       {"b.csv", "patient 'p1': make run: give CT="},
                                                       {"c.csv", "row 3: patient 'p1' appears twice"}};
  for (const auto& [file, said] : cases) {
    const auto log = dir / (std::string(file) + ".txt");
    EXPECT_NE(test::run(make + (dir / file).string() + " > " + log.string() + " 2>&1"), 0) << file;
    EXPECT_NE(test::slurp(log).find(said), std::string::npos) << test::slurp(log);
  }
  EXPECT_FALSE(fs::exists(dir / "out/p1")) << "a refused table left results";
  fs::remove_all(dir);
}

// A breathing-cycle patient in the table (phase_cts, a quoted cell of the phases in order): the
// workflow has one segmentation job per phase after the first (segment_phase, OUT/<patient>/
// phases/KK/) and the simulation waits for all of them; the dry run lists them.
TEST(Cohort, ABreathingCyclePatientSegmentsEveryPhase) {
  const auto dir = test::scratch("cohort-cycle");
  std::string cts;
  for (int k = 0; k < 4; ++k) {
    const auto f = dir / ("p" + std::to_string(k) + ".nii.gz");
    test::write_file(f, "");  // a dry run only checks that the inputs exist
    cts += (k ? "," : "") + f.string();
  }
  // A second patient's cycle as one 4-D CT (3 phases; make graph counts them from its header).
  test::write_file(dir / "phantom.json", "{\"supersample\": 1}");
  ASSERT_EQ(test::run(test::bin_dir().string() + "/lungmps-phantom --phases 3 --four-d nifti --params " + (dir / "phantom.json").string() +
                      " --out " + (dir / "ph").string() + " 2>/dev/null"),
            0);
  test::write_file(dir / "cohort.csv",
                   "patient,phase_cts,ct4d,ct4d_first,spacing\ncycle1,\"" + cts + "\",,,7\ncycle2,,ph/phases/ct_4d.nii.gz,1,7\n");
  const std::string cmd = "snakemake -s " + (test::source_dir() / "workflow/Snakefile").string() + " -d " + (dir / "out").string() +
                          " --cores 2 --dry-run --config cohort=" + (dir / "cohort.csv").string() + " bin=" + test::bin_dir().string() +
                          " > " + (dir / "dry.txt").string() + " 2>&1";
  ASSERT_EQ(test::run("mkdir -p " + (dir / "out").string() + " && " + cmd), 0) << test::slurp(dir / "dry.txt");
  const std::string dry = test::slurp(dir / "dry.txt");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(dry, m, std::regex("\\nsegment_phase\\s+(\\d+)\\s"))) << dry;
  EXPECT_EQ(std::stoi(m[1]), 3 + 2);
  ASSERT_TRUE(std::regex_search(dry, m, std::regex("\\nphases\\s+(\\d+)\\s"))) << dry;
  EXPECT_EQ(std::stoi(m[1]), 1) << "cycle2's 4-D CT split once";
  ASSERT_TRUE(std::regex_search(dry, m, std::regex("rule simulate:\\n\\s+input: ([^\\n]*cycle1[^\\n]*)"))) << dry;
  for (const char* k : {"01", "02", "03"})
    EXPECT_NE(m[1].str().find("phases/" + std::string(k) + "/segment.json"), std::string::npos) << m[1];
  // cycle2: each phase's segmentation waits for the split, which starts at the file's phase 1.
  ASSERT_TRUE(std::regex_search(dry, m, std::regex("rule segment:\\n\\s+input: ([^\\n]*cycle2[^\\n]*)"))) << dry;
  EXPECT_NE(m[1].str().find("cycle2/phases_ct/phases.json"), std::string::npos) << m[1];
  ASSERT_TRUE(std::regex_search(dry, m, std::regex("rule phases:\\n\\s+input: ([^\\n]*)"))) << dry;
  EXPECT_NE(m[1].str().find("ct_4d.nii.gz"), std::string::npos) << m[1];
  fs::remove_all(dir);
}
