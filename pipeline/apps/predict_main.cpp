// lungmps-predict: a start label map and one breathing amplitude (or a trace of it against time) ->
// DIR/displacement.mha (the population breathing model's motion, segmentation/breathing.hpp: what
// lungmps-simulate's predictive drive moves the lungs' surfaces along), DIR/alignment.json (each
// lung's stretches as a map) and DIR/labels.nii.gz (the start labels carried by the motion); with a
// trace, DIR/profile.csv and DIR/scene.json put the scene on it.
#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/config.hpp"
#include "particles/format.hpp"
#include "pipeline/simulate/alignment.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/stage.hpp"
#include "segmentation/breathing.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/metrics.hpp"

using namespace lungmps;

int main(int argc, char** argv) {
  seg::BreathingModel model;
  StageDef def;
  def.name = "predict";
  def.summary = "each lung's breathing motion from the start labels and one amplitude (a population model)";
  def.description =
      "Predicts where each lung goes at one breathing amplitude, from the start label map alone: each lung\n"
      "stretched along LR, AP and SI about its medial wall, its posterior wall and its apex, the log volume\n"
      "ratio shared between the axes by population fractions (--params: si_fraction, ap_fraction, lr_fraction).\n"
      "The amplitude is one number: --volume-change-ml (both lungs together), --diaphragm-mm (the dome's\n"
      "descent), or --end-labels, from which only the lungs' volume change is taken; or --trace, the amplitude\n"
      "against time (the maps at its largest, the --scene put on its profile). The kinematics (--params\n"
      "kinematics): columns (each axis's strain carried along the lung's lines from the wall that holds them:\n"
      "the apex, the posterior and the medial wall) or affine (each lung's map). Writes DIR/displacement.mha\n"
      "(the motion: a vector image on the start grid, mm, LPS, for lungmps-simulate --target-displacement),\n"
      "DIR/alignment.json (each lung's stretches as a map, as lungmps-align writes them), DIR/labels.nii.gz\n"
      "(the start labels carried by the motion) and DIR/predict.json.";
  def.options = {{"labels", "FILE", "start label map (right lung 1, left lung 2; the tumor and airways are carried by their lung)", true},
                 StageOption::number("volume-change-ml", "ML", "the lungs' volume change from start to end (ml; negative: expiration)",
                                     nullptr, Range::closed(-1e5, 1e5)),
                 StageOption::number("diaphragm-mm", "MM", "the diaphragm dome's descent from start to end (mm; negative: it rises)",
                                     nullptr, Range::closed(-300, 300)),
                 {"end-labels", "FILE", "end label map: only the lungs' volume change is taken from it", false},
                 {"trace", "FILE",
                  "the amplitude against time (CSV time_s,volume_change_ml or time_s,diaphragm_mm): the maps at its largest |amplitude|, "
                  "DIR/profile.csv the factor amplitude(t) / that, DIR/scene.json the --scene with every load and growth on that profile "
                  "until the trace's last time",
                  false},
                 {"scene", "FILE", "with --trace: the scene to put on the trace's profile (pipeline/scenes/predict.json)", false},
                 {"ct", "FILE",
                  "the start CT (HU) of the labels: with the columns kinematics each voxel's length counts by its regional compliance "
                  "from its air fraction (--params compliance, tlc_air_fraction)",
                  false},
                 {"superior", "AXIS", "which way is superior: auto (from the lungs' shapes), +z or -z", false}};
  def.read_params = [&](ConfigReader& r) { model = seg::read_breathing_model(r); };
  def.run = [&](StageContext& ctx) {
    const std::string lp = ctx.arg("labels");
    ctx.add_input("labels", lp);
    const int given = int(ctx.has("volume-change-ml")) + int(ctx.has("diaphragm-mm")) + int(ctx.has("end-labels")) + int(ctx.has("trace"));
    if (given != 1) throw UsageError("give one amplitude: --volume-change-ml ML, --diaphragm-mm MM, --end-labels FILE or --trace FILE");
    if (ctx.has("trace") != ctx.has("scene")) throw UsageError("--trace and --scene go together (the scene is put on the trace's profile)");
    const auto start = seg::read_labels(lp);
    const auto frame = seg::check_frame(start, ctx.arg_or("superior", "auto"), lp, [&](const std::string& m) { ctx.log.warn(m); });
    seg::BreathingAmplitude amp;
    seg::BreathingTrace trace;
    std::string source = "given";
    if (ctx.has("end-labels")) {
      ctx.add_input("end_labels", ctx.arg("end-labels"));
      const auto end = seg::read_labels(ctx.arg("end-labels"));
      const double v0 = seg::lungs_volume_ml(start), v1 = seg::lungs_volume_ml(end);
      if (!(v1 > 0)) throw InputError(ctx.arg("end-labels") + ": holds neither lung (labels 1 and 2)");
      amp = {"volume_change_ml", v1 - v0};
      source = "measured from " + ctx.arg("end-labels");
    } else if (ctx.has("trace")) {
      ctx.add_input("trace", ctx.arg("trace"));
      trace = seg::read_breathing_trace(ctx.arg("trace"));
      amp = {trace.kind, trace.samples[trace.peak].second};
      source = "the largest of " + ctx.arg("trace") + ", at " + nlohmann::json(trace.samples[trace.peak].first).dump() + " s";
    } else if (ctx.has("volume-change-ml")) {
      amp = {"volume_change_ml", ctx.number("volume-change-ml")};
    } else {
      amp = {"diaphragm_mm", ctx.number("diaphragm-mm")};
    }
    // The value as it round-trips (the same bits when given back by hand).
    ctx.log.info("amplitude: " + amp.kind + " " + nlohmann::json(amp.value).dump() + " (" + source + ")");
    // Regional compliance from the start CT (columns kinematics, compliance "ct"): it shares the
    // strain within each lung and a volume change between the two.
    Volume<float> compliance;
    std::array<double, 3> mean_compliance{0, 0, 0};
    nlohmann::json compliance_record = {{"source", "uniform"}};
    if (ctx.has("ct") && model.kinematics == "columns" && model.compliance == "ct") {
      ctx.add_input("ct", ctx.arg("ct"));
      compliance = seg::regional_compliance(start, seg::read_ct(ctx.arg("ct")), model, ctx.arg("ct"));
      compliance_record = {{"source", ctx.arg("ct")}, {"tlc_air_fraction", model.tlc_air_fraction}};
      mean_compliance = seg::lung_mean_compliance(start, compliance);
      for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2)}) {
        const double mean = mean_compliance[l];
        if (!(mean > 0)) continue;
        double sq = 0;
        std::size_t n = 0;
        for (std::size_t lin = 0; lin < start.data.size(); ++lin)
          if (start.data[lin] == l) sq += std::pow(double(compliance.data[lin]) - mean, 2), ++n;
        const double sd = std::sqrt(sq / double(n));
        compliance_record[seg::label_key(l)] = {{"mean", mean}, {"relative_sd", sd / mean}};
        ctx.log.info(seg::label_key(l) + ": regional compliance from " + ctx.arg("ct") + ", mean " + format_number(mean, 4) + ", SD " +
                     format_number(100 * sd / mean, 3) + " % of it");
      }
    }
    const bool by_compliance = model.volume_share == "compliance" && !compliance.data.empty();
    if (model.volume_share == "compliance" && !by_compliance)
      ctx.log.warn(
          "volume_share compliance needs the start CT (--ct) and compliance ct with the columns kinematics: the lungs share the "
          "volume change by their volume");
    const auto lungs = seg::breathing_maps(start, amp, model, frame.superior_z, lp, by_compliance ? &mean_compliance : nullptr);
    const auto field = seg::breathing_field(start, lungs, model, frame.superior_z, compliance.data.empty() ? nullptr : &compliance);
    std::vector<seg::LabelAlignment> al;
    nlohmann::json per = nlohmann::json::object();
    for (const auto& b : lungs) {
      seg::LabelAlignment la;
      la.label = b.label;
      la.start_ml = b.start_ml;
      la.end_ml = b.start_ml * b.volume_ratio();
      la.start_centroid = la.end_centroid = b.anchor_mm;
      seg::AlignStage st;
      st.name = "breathing";
      st.map = b.map;
      la.stages.push_back(st);
      al.push_back(la);
      // The base's descent: the largest inferior displacement of the lung's voxels in the field.
      double descent = 0;
      for (std::size_t lin = 0; lin < start.data.size(); ++lin)
        if (start.data[lin] == b.label) descent = std::max(descent, -double(field.data[lin][2]) * frame.superior_z);
      per[seg::label_key(b.label)] = {{"start_ml", b.start_ml},        {"height_mm", b.height_mm},         {"anchor_mm", b.anchor_mm},
                                      {"stretch_lr_ap_si", b.stretch}, {"volume_ratio", b.volume_ratio()}, {"base_descent_mm", descent}};
      ctx.log.info(seg::label_key(b.label) + ": stretch LR " + format_number(b.stretch[0], 4) + ", AP " + format_number(b.stretch[1], 4) +
                   ", SI " + format_number(b.stretch[2], 4) + " (volume x" + format_number(b.volume_ratio(), 4) + ", the base " +
                   format_number(descent, 3) + " mm down)");
    }
    const auto doc = alignment_json(al, lp, "");
    write_json_atomic(ctx.output("alignment.json"), doc);
    ctx.add_output("alignment.json");
    write_atomic(ctx.output("displacement.mha"), [&](const std::string& t) { seg::write_vector(t, field); });
    ctx.add_output("displacement.mha");
    const auto carried = model.kinematics == "affine" ? seg::carry_labels(start, lungs) : seg::carry_labels_by_field(start, field);
    write_atomic(ctx.output("labels.nii.gz"), [&](const std::string& t) { seg::write_labels(t, carried); });
    ctx.add_output("labels.nii.gz");
    nlohmann::json trace_record = nullptr;
    if (ctx.has("trace")) {
      // The profile: the factor amplitude(t) / peak, on which the maps are interpolated (A_s = I + s (A - I):
      // the volume follows the trace to first order in the strain).
      std::string csv = "time_s,factor\n";
      for (const auto& [t, v] : trace.samples) csv += nlohmann::json(t).dump() + "," + nlohmann::json(v / amp.value).dump() + "\n";
      write_text_atomic(ctx.output("profile.csv"), csv);
      ctx.add_output("profile.csv");
      ctx.add_input("scene", ctx.arg("scene"));
      auto scene = read_json_file(ctx.arg("scene"));
      for (const char* part : {"loads", "growth", "constraints"})
        if (scene.contains(part))
          for (auto& e : scene[part]) {
            if (std::string(part) == "constraints" && !e.contains("profile")) continue;  // a limit, not a motion
            e.erase("ramp_s");
            e["profile"] = "csv";
            e["profile_csv"] = "profile.csv";
          }
      scene["time"]["end_s"] = trace.samples.back().first;
      scene["description"] = scene.value("description", std::string("scene")) + ", on the breathing trace " + ctx.arg("trace");
      write_json_atomic(ctx.output("scene.json"), scene);
      ctx.add_output("scene.json");
      trace_record = {{"file", ctx.arg("trace")},
                      {"samples", trace.samples.size()},
                      {"peak_time_s", trace.samples[trace.peak].first},
                      {"end_s", trace.samples.back().first}};
    }
    ctx.results = {{"amplitude", {{"kind", amp.kind}, {"value", amp.value}, {"source", source}}},
                   {"trace", trace_record},
                   {"model",
                    {{"si_fraction", model.si_fraction},
                     {"ap_fraction", model.ap_fraction},
                     {"lr_fraction", model.lr_fraction},
                     {"kinematics", model.kinematics},
                     {"compliance", compliance_record}}},
                   {"superior_z", frame.superior_z},
                   {"lungs", per}};
  };
  return run_stage(def, argc, argv);
}
