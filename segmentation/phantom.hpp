#pragma once
// A digital thorax phantom, defined analytically in the patient (LPS) frame, millimetres:
// body with fat, chest wall soft tissue, ribs, sternum, spine, heart, trachea and main bronchi,
// two lungs with vessels, diaphragm domes, a 3 cm tumor in the left lower lobe, a couch, CT noise.
// The end-inhale state carries the lungs (with vessels, intrapulmonary bronchi and the tumor)
// along a smooth, known displacement field u(X); the tumor, being stiff, moves rigidly with u at
// its centre; everything else stays where it is.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps::seg {

struct PhantomSpec {
  Vec3d spacing_mm{2.5, 2.5, 3.0};
  double noise_hu = 20.0;            // standard deviation of the added Gaussian noise
  std::uint64_t seed = 20090520;     // noise seed (deterministic, independent of thread count)
  double diaphragm_descent_mm = 22;  // SI displacement at the lung base
  double ap_expansion_mm = 4;        // anterior lung surface moves this much anteriorly
  double lr_expansion_mm = 2;        // lateral lung surfaces move this much laterally
  int supersample = 2;               // CT samples per voxel and axis (partial volume)
  double landmark_step_mm = 15;      // spacing of the true corresponding points
  // The patient: the whole anatomy and its motion scaled by anatomy_scale about the origin (a
  // smaller or larger thorax on the same field of view), the tumor a sphere at tumor_centre_mm
  // (exhale, mm LPS) of tumor_radius_mm, which must lie inside one lung.
  double anatomy_scale = 1;
  Vec3d tumor_centre_mm{85, 35, -50};
  double tumor_radius_mm = 15;
  // Breathing cycle (--phases): the AP motion leads the SI motion on the way in and lags it on the
  // way out by this fraction of its amplitude (a loop in the AP-SI plane: hysteresis).
  double ap_hysteresis = 0.3;
  // A breath-hold pair with the patient moved on the table between the two scans: the inhale
  // state's whole phantom shifted by this (mm; a cycle's phase by its SI fraction).
  Vec3d table_shift_mm{0, 0, 0};
  // The field of view's SI extent (mm, patient frame; room for a large motion or shift).
  std::array<double, 2> fov_z_mm{-165, 150};
};

// A different patient from a seed (deterministic): anatomy_scale in [0.88, 1.05], a tumor of radius
// 8-15 mm at a place drawn inside either lung (6 mm of lung around it), and the noise seed; the
// other fields are kept from base.
PhantomSpec vary_patient(PhantomSpec base, std::uint64_t seed);

enum class Phase { exhale, inhale };

// How far along the exhale -> inhale field each component of the motion is (0 exhale, 1 inhale).
struct Breath {
  double lr = 0, ap = 0, si = 0;
  bool at_rest() const { return lr == 0 && ap == 0 && si == 0; }
};
Breath breath_of(Phase p);
// Phase k of a cycle of n (k = 0 exhale, k = n/2 inhale): SI and LR follow (1 - cos 2 pi k/n) / 2,
// AP the same plus ap_hysteresis / 2 sin(2 pi k/n).
Breath cycle_phase(int k, int n, double ap_hysteresis);

// Label values (the same as lungmps-segment writes).
enum Label : std::uint8_t { kBackground = 0, kRightLung = 1, kLeftLung = 2, kAirway = 3, kTumor = 4 };

struct PhantomCase {
  CtVolume ct;
  LabelVolume labels;
};

struct Landmark {
  std::string name;
  Vec3d exhale, inhale;  // mm, LPS
};

class ThoraxPhantom {
 public:
  explicit ThoraxPhantom(const PhantomSpec& spec = {});
  const ImageGrid& grid() const { return grid_; }
  const PhantomSpec& spec() const { return spec_; }
  PhantomCase make(Phase phase) const { return make(breath_of(phase), phase == Phase::inhale ? 1 : 0); }
  // The state at breath b; noise_stream picks the CT noise (0 the exhale's, 1 the inhale's, k + 1 a
  // cycle's phase k > 0).
  PhantomCase make(const Breath& b, int noise_stream) const;
  std::vector<Landmark> landmarks(const Breath& b = {1, 1, 1}) const;
  // The displacement field exhale -> inhale of lung tissue (mm), and its inverse map.
  Vec3d displacement(const Vec3d& X) const { return displacement(X, {1, 1, 1}); }
  Vec3d displacement(const Vec3d& X, const Breath& b) const;
  Vec3d inhale_to_exhale(const Vec3d& x) const;
  Vec3d tumor_centre_mm() const { return scaled(tumor_c_); }
  double tumor_radius_mm() const { return scale_ * tumor_r_; }
  // Whether the ball of radius r_mm about x (exhale, mm) lies in one lung's parenchyma (no airway).
  bool ball_in_lung(const Vec3d& x, double r_mm) const;

 private:
  struct Tissue {
    float hu;
    std::uint8_t label;
  };
  bool lung_tissue(const Vec3d& X, Tissue* t, bool with_tumor) const;  // reference (exhale) lung model
  bool in_tumor(const Vec3d& X) const;
  Tissue static_tissue(const Vec3d& x) const;  // everything that does not move
  int lung_side(const Vec3d& X) const;         // 1 right, 2 left, 0 none
  Tissue tissue(const Vec3d& x, const Breath& b) const;
  double jacobian(const Vec3d& X, const Breath& b) const;
  // The anatomy is defined at scale 1 (the reference frame): a patient point x is the reference
  // point x / scale, and the reference field u_ref gives u(x) = scale u_ref(x / scale).
  Vec3d ref_displacement(const Vec3d& X, const Breath& b = {1, 1, 1}) const;
  Vec3d ref_inhale_to_exhale(const Vec3d& x, const Breath& b = {1, 1, 1}) const;
  Vec3d to_ref(const Vec3d& x) const { return {x[0] / scale_, x[1] / scale_, x[2] / scale_}; }
  Vec3d scaled(const Vec3d& X) const { return {X[0] * scale_, X[1] * scale_, X[2] * scale_}; }
  Vec3d shifted(const Vec3d& x, const Breath& b) const {
    return {x[0] + b.si * spec_.table_shift_mm[0], x[1] + b.si * spec_.table_shift_mm[1], x[2] + b.si * spec_.table_shift_mm[2]};
  }

  PhantomSpec spec_;
  ImageGrid grid_;
  double scale_ = 1;
  Vec3d tumor_c_;  // reference frame
  double tumor_r_;
};

}  // namespace lungmps::seg
