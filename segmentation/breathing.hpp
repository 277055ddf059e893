#pragma once
// A population breathing model: where each lung goes at one breathing amplitude, from the start
// label map alone. Each lung's inspiration is the affine map
//
//   y = A (x - c) + c,   A = diag(s_LR, s_AP, s_SI),   ln s_a = f_a ln r,   f_LR + f_AP + f_SI = 1,
//
// c its anchor (the lung's apex for SI: the top of the lung stays, the base descends with the
// diaphragm; its posterior wall for AP: the anterior wall moves forward with the ribs' pump handle;
// its medial wall for LR: the lateral wall moves out with their bucket handle), r its volume ratio.
// The fractions f_a are population values (docs/predict.md gives their source), never fitted to a
// case. The amplitude is one number: the lungs' volume change in ml (the same r for both lungs,
// r = 1 + dV / V), or the diaphragm's descent in mm (each lung's s_SI = 1 + D / H, H its height).
//
// The displacement the stretches give (breathing_field), by the model's kinematics:
// - "columns" (the default): each axis's strain s_a - 1 carried along the lines of the lung from the
//   wall that holds them, through lung tissue only,
//
//     u_a(x) = -(s_a - 1) L_a(x) n_a,
//
//   L_a(x) the length of lung on the line through x along axis a between x and the lung's first voxel
//   on the anchor's side (voxel centre to voxel centre), n_a the unit vector towards that side (SI:
//   superior, AP: posterior, LR: medial). Every column of lung hangs from the chest wall above it and
//   its bottom descends with the diaphragm by its own length's strain; a lung shaped like a box moves
//   as the affine map. The tumor and the airways add no length (they do not inflate) and are carried.
//   With the start CT (compliance "ct", the default where one is given) each voxel's length counts
//   by its regional compliance, w / mean(w) over its lung, from the Salazar-Knowles pressure-volume
//   curve: a region's gas volume per tissue volume g = F / (1 - F), F = -HU / 1000 its air fraction,
//   grows by dg = K (g_max - g) dP, so its volumetric strain per pressure step is
//
//     w = (g_max - g) / (1 + g),   g_max = F_TLC / (1 - F_TLC),
//
//   F_TLC the air fraction every region reaches at total lung capacity (tlc_air_fraction, 0.9): the
//   denser regions at the start (the dependent, posterior lung and the base) inflate more, as
//   regional ventilation does; tissue denser than F = 0.5 (vessels, airway walls) and air beyond
//   F_TLC add no length.
// - "affine": u(x) = A (x - c) + c - x, each lung's map as it is.
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "particles/grid.hpp"
#include "segmentation/align.hpp"

namespace lungmps::seg {

struct BreathingModel {
  double si_fraction = 2.0 / 3.0;  // of ln r: the diaphragm's share of the tidal volume (supine)
  double ap_fraction = 1.0 / 6.0;  // the rib cage's share, split evenly between AP and LR
  double lr_fraction = 1.0 / 6.0;
  std::string kinematics = "columns";   // columns | affine (above)
  std::string compliance = "ct";        // ct (from the start CT where one is given) | uniform
  double tlc_air_fraction = 0.9;        // F_TLC: the regions' air fraction at total lung capacity
  double compliance_scale_mm = 20;      // the region (box side) whose mean air fraction sets w
  std::string volume_share = "volume";  // volume | compliance: how a volume change goes to the lungs (breathing_maps)
};
// The model's keys (si_fraction, ap_fraction, lr_fraction: each in [0, 1], their sum 1; kinematics;
// compliance; tlc_air_fraction).
BreathingModel read_breathing_model(ConfigReader& r);

struct BreathingAmplitude {
  std::string kind;  // "volume_change_ml" or "diaphragm_mm"
  double value = 0;
};

struct LungBreathing {
  std::uint8_t label = 0;
  double start_ml = 0, height_mm = 0;
  Vec3d anchor_mm{0, 0, 0};
  Vec3d stretch{1, 1, 1};  // s_LR, s_AP, s_SI
  AffineMap map;
  double volume_ratio() const { return stretch[0] * stretch[1] * stretch[2]; }
};

// A breathing trace: the amplitude against time for a whole cycle or any part of one. CSV with the
// header time_s,volume_change_ml or time_s,diaphragm_mm, then one row per sample, times increasing
// from 0 or later. InputError naming the file and line for anything else, fewer than two rows, a
// non-finite number, or a trace that never leaves 0.
struct BreathingTrace {
  std::string kind;                                // volume_change_ml | diaphragm_mm
  std::vector<std::pair<double, double>> samples;  // (time_s, amplitude)
  std::size_t peak = 0;                            // the sample of the largest |amplitude|
};
BreathingTrace read_breathing_trace(const std::string& path);

// The lungs' volume (ml) of labels 1 and 2.
double lungs_volume_ml(const LabelVolume& v);

// Each lung's map (labels 1 and 2, those present) at the amplitude. superior_z: +1 where the map's
// +z is superior (LPS), -1 where the frame is flipped (check_frame). A volume change goes to the
// lungs by their volume V_l alone (the same ratio for both), or, given each lung's mean regional
// compliance w_l (mean_compliance[l], regional_compliance: the same pleural pressure swing inflates
// both), by w_l V_l: dV_l = dV w_l V_l / sum_k w_k V_k. InputError naming `source` where neither lung
// is present, and where the amplitude asks a volume ratio outside 0.3-3.
std::vector<LungBreathing> breathing_maps(const LabelVolume& start, const BreathingAmplitude& amp, const BreathingModel& model,
                                          double superior_z, const std::string& source,
                                          const std::array<double, 3>* mean_compliance = nullptr);

// Each lung's mean regional compliance (index 1 the right lung, 2 the left; 0 where absent).
std::array<double, 3> lung_mean_compliance(const LabelVolume& start, const Volume<float>& compliance);

// The start labels carried by the maps: every label by the map of its own lung, other labels (the
// tumor, the airways) by that of the lung whose centroid is nearest theirs; on a grid of the start's
// spacing and direction that holds the start and the carried labels.
LabelVolume carry_labels(const LabelVolume& start, const std::vector<LungBreathing>& lungs);

// The model's displacement field (mm, LPS; x + u(x) is where start point x goes) on the start grid,
// by model.kinematics: every voxel of a lung or of a label it carries, extended three voxels beyond
// them (the mean of the set neighbours) so that trilinear sampling at the lungs' surface sees no zeros.
// compliance: the regional compliance w on the start grid (regional_compliance), or null: uniform.
VectorVolume breathing_field(const LabelVolume& start, const std::vector<LungBreathing>& lungs, const BreathingModel& model,
                             double superior_z, const Volume<float>* compliance = nullptr);

// The regional compliance w of every start voxel (above), the CT sampled at its centre (nearest
// voxel; 0 outside the CT). InputError naming `source` where a lung has no voxel of parenchyma
// (air fraction between 0.5 and F_TLC) or lies outside the CT.
Volume<float> regional_compliance(const LabelVolume& start, const CtVolume& ct, const BreathingModel& model, const std::string& source);

// The start labels carried by a displacement field (each start voxel's eight sub-voxel points moved
// to x + u(x)), on the start's grid grown to hold them.
LabelVolume carry_labels_by_field(const LabelVolume& start, const VectorVolume& u);

}  // namespace lungmps::seg
