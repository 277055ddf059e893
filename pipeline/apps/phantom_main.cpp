// lungmps-phantom: writes the digital thorax phantom (end-exhale and end-inhale CT, true label
// maps, true corresponding points) that sample_ct/ holds.
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "particles/config.hpp"
#include "particles/error.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/stage.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/phantom.hpp"

using namespace lungmps;

int main(int argc, char** argv) {
  seg::PhantomSpec spec;
  StageDef def;
  def.name = "phantom";
  def.summary = "make a digital thorax phantom with a known breathing motion";
  def.description =
      "Makes a digital thorax phantom in the patient (LPS) frame: end-exhale and end-inhale CT (HU), their true\n"
      "label maps (1 right lung, 2 left lung, 3 airways, 4 tumor) and landmarks.csv, true corresponding points\n"
      "(name,x0,y0,z0,x1,y1,z1 in mm). The inhale state moves the lungs along a known smooth field.";
  def.read_params = [&](ConfigReader& r) {
    auto sp = r.numbers("spacing_mm", {2.5, 2.5, 3.0}, 3, Range::closed(0.5, 10), "voxel spacing x,y,z");
    spec.spacing_mm = {sp[0], sp[1], sp[2]};
    spec.noise_hu = r.number("noise_hu", spec.noise_hu, Range::closed(0, 200), "Gaussian noise SD");
    spec.seed = std::uint64_t(r.integer("seed", long(spec.seed), 0, 1L << 40, "noise seed"));
    spec.diaphragm_descent_mm = r.number("diaphragm_descent_mm", spec.diaphragm_descent_mm, Range::closed(0, 80));
    spec.ap_expansion_mm = r.number("ap_expansion_mm", spec.ap_expansion_mm, Range::closed(0, 40));
    spec.lr_expansion_mm = r.number("lr_expansion_mm", spec.lr_expansion_mm, Range::closed(0, 40));
    spec.supersample = int(r.integer("supersample", spec.supersample, 1, 4, "CT samples per voxel and axis"));
    spec.landmark_step_mm = r.number("landmark_step_mm", spec.landmark_step_mm, Range::closed(3, 100));
    spec.anatomy_scale =
        r.number("anatomy_scale", spec.anatomy_scale, Range::closed(0.8, 1.1), "the anatomy and its motion scaled about the origin");
    auto tc = r.numbers("tumor_centre_mm", {spec.tumor_centre_mm[0], spec.tumor_centre_mm[1], spec.tumor_centre_mm[2]}, 3,
                        Range::closed(-200, 200), "tumor centre at exhale (LPS); must lie inside a lung");
    spec.tumor_centre_mm = {tc[0], tc[1], tc[2]};
    spec.tumor_radius_mm = r.number("tumor_radius_mm", spec.tumor_radius_mm, Range::closed(3, 30));
    spec.ap_hysteresis = r.number("ap_hysteresis", spec.ap_hysteresis, Range::closed(0, 1),
                                  "--phases: AP leads SI on the way in and lags on the way out by this fraction");
    auto ts = r.numbers("table_shift_mm", {0, 0, 0}, 3, Range::closed(-100, 100),
                        "the inhale state's whole anatomy shifted by this (a breath-hold pair with the patient moved on the table)");
    spec.table_shift_mm = {ts[0], ts[1], ts[2]};
    auto fz = r.numbers("fov_z_mm", {-165, 150}, 2, Range::closed(-400, 400), "the field of view's SI extent (low, high)");
    if (!(fz[1] - fz[0] >= 100)) r.fail("fov_z_mm", "must span 100 mm or more, low first");
    spec.fov_z_mm = {fz[0], fz[1]};
  };
  def.options = {StageOption::integer("seed", "N",
                                      "another patient from seed N: anatomy_scale, tumor_centre_mm, tumor_radius_mm and seed drawn from N "
                                      "(overriding --params)",
                                      nullptr, 0, 1099511627776L),
                 StageOption::integer("phases", "N",
                                      "a breathing cycle of N phases instead of the two states: DIR/phases/phase_KK_{ct,labels}.nii.gz, "
                                      "landmarks_KK.csv (phase 0 -> K) and phases.csv (each phase's amplitudes and true tumor centre)",
                                      nullptr, 2, 20),
                 {"four-d", "FORMATS",
                  "with --phases, the phases as one 4-D CT too: nifti (DIR/phases/ct_4d.nii.gz), dicom (DIR/phases/dicom_4d/: one "
                  "series per phase, one study and frame of reference, the phase in (0020,0100) and the series description) "
                  "or nifti,dicom",
                  false}};
  def.run = [&](StageContext& ctx) {
    if (ctx.has("seed")) { spec = seg::vary_patient(spec, std::uint64_t(ctx.integer("seed"))); }
    seg::ThoraxPhantom ph(spec);
    if (!ph.ball_in_lung(spec.tumor_centre_mm, spec.tumor_radius_mm))
      throw UsageError("tumor_centre_mm / tumor_radius_mm: the tumor does not lie inside one lung's parenchyma");
    const auto& g = ph.grid();
    ctx.log.info("grid " + std::to_string(g.size[0]) + " x " + std::to_string(g.size[1]) + " x " + std::to_string(g.size[2]) + " voxels");
    nlohmann::json phases = nlohmann::json::object();
    bool four_d_nifti = false, four_d_dicom = false;
    if (ctx.has("four-d")) {
      if (!ctx.has("phases")) throw UsageError("--four-d writes the phases of --phases N");
      for (const auto& f : split_csv_line(ctx.arg("four-d"))) {
        if (f == "nifti") four_d_nifti = true;
        else if (f == "dicom") four_d_dicom = true;
        else throw UsageError("--four-d: '" + f + "' is not a format (nifti, dicom)");
      }
    }
    if (ctx.has("phases")) {
      const int n = int(ctx.integer("phases"));
      std::filesystem::create_directories(ctx.out / "phases");
      std::string table =
          "# lungmps-phantom --phases: amplitude of each motion component (0 exhale, 1 inhale) and the true tumor centre (mm, LPS)\n"
          "phase,lr,ap,si,tumor_x_mm,tumor_y_mm,tumor_z_mm\n";
      const auto tc = ph.tumor_centre_mm();
      std::vector<CtVolume> cts;
      if (four_d_dicom) std::filesystem::remove_all(ctx.output("phases/dicom_4d"));  // no series of an earlier run left beside
      seg::DicomSeriesSpec dicom;                                                    // one study and one frame of reference for every phase
      dicom.study_uid = "2.25.4242" + std::to_string(spec.seed) + "1";
      dicom.frame_uid = "2.25.4242" + std::to_string(spec.seed) + "2";
      for (int k = 0; k < n; ++k) {
        const auto b = seg::cycle_phase(k, n, spec.ap_hysteresis);
        char name[32];
        std::snprintf(name, sizeof name, "phases/phase_%02d", k);
        const auto c = ph.make(b, k == 0 ? 0 : k + 1);
        write_atomic(ctx.output(std::string(name) + "_ct.nii.gz"), [&](const std::string& t) { seg::write_ct(t, c.ct); });
        write_atomic(ctx.output(std::string(name) + "_labels.nii.gz"), [&](const std::string& t) { seg::write_labels(t, c.labels); });
        std::vector<PointPair> pairs;
        for (const auto& l : ph.landmarks(b)) pairs.push_back({l.name, l.exhale, l.inhale});
        write_text_atomic(ctx.output(std::string(name).replace(7, 6, "landmarks_") + ".csv"), point_pairs_csv(pairs));
        for (const char* f : {"_ct.nii.gz", "_labels.nii.gz"}) ctx.add_output(std::string(name) + f);
        if (four_d_nifti) cts.push_back(c.ct);
        if (four_d_dicom) {
          // Written in reverse so that neither file names nor the folder's order give the phases.
          char pc[64];
          std::snprintf(pc, sizeof pc, "Phantom 4D T=%d%%", int(std::lround(100.0 * k / n)));
          dicom.series_uid = "2.25.4242" + std::to_string(spec.seed) + "3" + std::to_string(n - k);
          dicom.file_prefix = "s" + std::to_string(n - k) + "_";
          dicom.tags = {{"0008|103e", pc}, {"0020|0100", std::to_string(k + 1)}, {"0020|0011", std::to_string(n - k)}};
          seg::write_dicom_series(ctx.output("phases/dicom_4d").string(), c.ct, dicom);
        }
        ctx.add_output(std::string(name).replace(7, 6, "landmarks_") + ".csv");
        const auto u = ph.displacement(tc, b);
        char row[256];
        std::snprintf(row, sizeof row, "%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", k, b.lr, b.ap, b.si, tc[0] + u[0], tc[1] + u[1], tc[2] + u[2]);
        table += row;
        phases[name + 7] = seg::label_report(c.labels);
        ctx.log.progress(double(k + 1) / n, "phase " + std::to_string(k) + " of " + std::to_string(n) + " written");
      }
      if (four_d_nifti) {
        write_atomic(ctx.output("phases/ct_4d.nii.gz"), [&](const std::string& t) { seg::write_ct_4d(t, cts, 1.0 / n); });
        ctx.add_output("phases/ct_4d.nii.gz");
      }
      if (four_d_dicom) ctx.add_output("phases/dicom_4d");
      write_text_atomic(ctx.output("phases/phases.csv"), table);
      ctx.add_output("phases/phases.csv");
    } else {
      for (auto phase : {seg::Phase::exhale, seg::Phase::inhale}) {
        const std::string n = phase == seg::Phase::exhale ? "exhale" : "inhale";
        const auto c = ph.make(phase);
        write_atomic(ctx.output(n + "_ct.nii.gz"), [&](const std::string& t) { seg::write_ct(t, c.ct); });
        write_atomic(ctx.output(n + "_labels.nii.gz"), [&](const std::string& t) { seg::write_labels(t, c.labels); });
        ctx.add_output(n + "_ct.nii.gz");
        ctx.add_output(n + "_labels.nii.gz");
        phases[n] = seg::label_report(c.labels);
        ctx.log.info(n + ": written");
      }
    }
    std::vector<PointPair> pairs;
    for (const auto& l : ph.landmarks()) pairs.push_back({l.name, l.exhale, l.inhale});
    write_text_atomic(ctx.output("landmarks.csv"), point_pairs_csv(pairs));
    ctx.add_output("landmarks.csv");
    const auto tc = ph.tumor_centre_mm();
    ctx.results = {{"grid", {{"size", g.size}, {"spacing_mm", g.spacing}, {"origin_mm", g.origin}}},
                   {"labels", phases},
                   {"landmarks", pairs.size()},
                   {"tumor_centre_exhale_mm", {tc[0], tc[1], tc[2]}},
                   {"tumor_radius_mm", ph.tumor_radius_mm()},
                   {"anatomy_scale", spec.anatomy_scale},
                   {"noise_seed", spec.seed}};
  };
  return run_stage(def, argc, argv);
}
