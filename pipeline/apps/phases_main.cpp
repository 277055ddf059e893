// lungmps-phases: a 4-D CT (a 4-D NIfTI / MetaImage / NRRD volume, or one DICOM folder with one
// series per phase) -> one 3-D CT per phase, in breathing order, for the phase segmentations and the
// cycle's simulation (make run CT4D=).
#include <cstdio>
#include <iostream>

#include "particles/error.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/stage.hpp"
#include "segmentation/image_io.hpp"

using namespace lungmps;

namespace {

// The scan in the order the run takes it: phase `first` of the file becomes phase 0.
seg::PhaseScan ordered_scan(const StageContext& ctx, std::size_t* first) {
  const std::string path = ctx.arg("ct4d");
  auto scan = seg::scan_phases(path);
  const long k = ctx.integer("first");
  if (std::size_t(k) >= scan.phases.size())
    throw UsageError("--first: " + std::to_string(k) + " is not a phase of " + path + " (0 to " + std::to_string(scan.phases.size() - 1) +
                     ")");
  *first = std::size_t(k);
  return scan;
}

std::string phase_file(std::size_t k) {
  char name[48];
  std::snprintf(name, sizeof name, "phase_%02zu_ct.nii", k);
  return name;
}

}  // namespace

int main(int argc, char** argv) {
  StageDef def;
  def.name = "phases";
  def.summary = "split a 4-D CT into one 3-D CT per phase, in breathing order";
  def.description =
      "Splits a 4-D CT into its phases: DIR/phase_KK_ct.nii (one 3-D CT per phase, HU, the scan's frame; uncompressed: an intermediate "
      "read once per stage) and DIR/phases.csv\n"
      "(each phase's source and the value it was ordered by). A 4-D volume file keeps the order of its fourth axis; a DICOM\n"
      "folder of one series per phase is ordered by the first phase tag every series has ((0020,9245) respiratory or (0020,9241)\n"
      "cardiac phase percentage, (0020,0100) temporal position identifier, (0020,9128) temporal position index, a percentage in\n"
      "the series description, (0018,1060) trigger time). --first K starts the cycle at phase K (e.g. end-exhale, T50, when the\n"
      "scanner's phase 0 is end-inhale). --count and --list answer on stdout without a run.";
  def.options = {{"ct4d", "PATH", "a 4-D .nii/.nii.gz/.mha/.nrrd volume, or a DICOM folder holding one series per phase", true},
                 StageOption::integer("first", "K", "the phase (0-based, in the file's order) the cycle starts from", 0, 0, 1000000),
                 StageOption::flag("count", "print the number of phases and exit (nothing written; for make and Snakemake)"),
                 StageOption::flag("list", "print the phases in the run's order (index, ordering value, source) and exit")};
  def.query_flags = {"count", "list"};
  def.query = [&](StageContext& ctx) {
    std::size_t first = 0;
    const auto scan = ordered_scan(ctx, &first);
    const std::size_t n = scan.phases.size();
    if (ctx.has("count")) {
      std::cout << n << "\n";
      return;
    }
    std::cout << "# " << ctx.arg("ct4d") << ": " << n << " phases (" << scan.kind << ", ordered by " << scan.order_by << ")\n";
    for (std::size_t k = 0; k < n; ++k) {
      const auto& p = scan.phases[(k + first) % n];
      std::cout << k << "\t" << p.order_value << "\t" << p.source << "\n";
    }
  };
  def.run = [&](StageContext& ctx) {
    const std::string path = ctx.arg("ct4d");
    std::size_t first = 0;
    const auto scan = ordered_scan(ctx, &first);
    const std::size_t n = scan.phases.size();
    ctx.add_input("ct4d", path);
    ctx.log.info(path + ": " + std::to_string(n) + " phases (" + scan.kind + ", ordered by " + scan.order_by + ")" +
                 (first ? ", the cycle starting at phase " + std::to_string(first) : std::string()));
    std::string csv = "phase,file,order_value,source\n";
    nlohmann::json phases = nlohmann::json::array();
    ImageGrid grid0;
    std::size_t done = 0;
    std::vector<nlohmann::json> rows(n);
    seg::read_phases(path, scan, [&](std::size_t k_file, const CtVolume& ct) {
      const std::size_t k = (k_file + n - first) % n;  // the run's index
      if (done == 0) grid0 = ct.grid;
      else if (ct.grid.size != grid0.size)
        throw InputError(path + ": phase " + std::to_string(k_file) + " (" + scan.phases[k_file].source +
                         ") has another grid than the first");
      const std::string f = phase_file(k);
      write_atomic(ctx.output(f), [&](const std::string& t) { seg::write_ct(t, ct); });
      ctx.add_output(f);
      rows[k] = {{"phase", k},
                 {"file", f},
                 {"order_value", scan.phases[k_file].order_value},
                 {"source", scan.phases[k_file].source},
                 {"series_uid", scan.phases[k_file].series_uid}};
      ++done;
      ctx.log.progress(double(done) / double(n), "phase " + std::to_string(k) + " written (" + scan.phases[k_file].source + ")");
    });
    for (const auto& r : rows) {
      std::string src = r["source"].get<std::string>();
      for (auto& c : src)
        if (c == ',' || c == '"') c = ' ';
      char b[64];
      std::snprintf(b, sizeof b, "%g", r["order_value"].get<double>());
      csv += std::to_string(r["phase"].get<std::size_t>()) + "," + r["file"].get<std::string>() + "," + b + "," + src + "\n";
      phases.push_back(r);
    }
    write_text_atomic(ctx.output("phases.csv"), csv);
    ctx.add_output("phases.csv");
    ctx.results = {{"kind", scan.kind},
                   {"ordered_by", scan.order_by},
                   {"first", first},
                   {"count", n},
                   {"grid", {{"size", grid0.size}, {"spacing_mm", grid0.spacing}, {"origin_mm", grid0.origin}}},
                   {"phases", phases}};
  };
  return run_stage(def, argc, argv);
}
