#include "segmentation/register.hpp"

#include <itkCommand.h>
#include <itkDiffeomorphicDemonsRegistrationFilter.h>
#include <itkHistogramMatchingImageFilter.h>
#include <itkMultiResolutionPDEDeformableRegistration.h>
#include <itkVector.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "particles/error.hpp"
#include "particles/voxelize.hpp"
#include "segmentation/itk_convert.hpp"
#include "segmentation/itk_ops.hpp"

namespace lungmps::seg {

namespace {

using FloatImage = Image3<float>;
using Vec = itk::Vector<float, 3>;
using FieldImage = itk::Image<Vec, 3>;
using Clock = std::chrono::steady_clock;

// The CT as float with everything outside the (grown) mask set to `outside`.
Volume<float> masked(const CtVolume& ct, const LabelVolume& mask, double margin_mm, double outside) {
  Volume<float> v(ct.grid);
  if (mask.data.empty()) {
    for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = float(ct.data[i]);
    return v;
  }
  const auto sdf = signed_distance_mm(mask);
  for (std::size_t i = 0; i < v.data.size(); ++i)
    v.data[i] = (mask.data[i] || sdf.data[i] <= margin_mm) ? float(ct.data[i]) : float(outside);
  return v;
}

// Progress of one level: the iteration count and the demons' RMS change, to the info callback.
class LevelObserver : public itk::Command {
 public:
  using Self = LevelObserver;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self) const RegisterInfoFn* info = nullptr;
  int level = 0;
  double last_rms = 0;
  void Execute(itk::Object* caller, const itk::EventObject& event) override { Execute((const itk::Object*)caller, event); }
  void Execute(const itk::Object* caller, const itk::EventObject& event) override {
    if (!itk::IterationEvent().CheckEvent(&event)) return;
    using Demons = itk::DiffeomorphicDemonsRegistrationFilter<FloatImage, FloatImage, FieldImage>;
    const auto* f = dynamic_cast<const Demons*>(caller);
    if (!f) return;
    last_rms = f->GetRMSChange();
    const auto it = f->GetElapsedIterations();
    if (info && *info && (it % 20 == 0))
      (*info)("register: level " + std::to_string(level) + ", iteration " + std::to_string(it) + ", RMS change " +
              std::to_string(last_rms));
  }
};

class LevelSwitch : public itk::Command {
 public:
  using Self = LevelSwitch;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self) LevelObserver* obs = nullptr;
  RegisterResult* res = nullptr;
  Clock::time_point t0 = Clock::now();
  void Execute(itk::Object* caller, const itk::EventObject& event) override { Execute((const itk::Object*)caller, event); }
  void Execute(const itk::Object*, const itk::EventObject& event) override {
    if (!itk::IterationEvent().CheckEvent(&event)) return;
    const auto t1 = Clock::now();
    if (obs->level > 0) {
      res->level_seconds.push_back(std::chrono::duration<double>(t1 - t0).count());
      res->level_rms_change.push_back(obs->last_rms);
    }
    t0 = t1;
    ++obs->level;
  }
};

}  // namespace

RegisterParams read_register_params(ConfigReader& r) {
  RegisterParams p;
  p.levels = int(r.integer("levels", p.levels, 1, 6, "multi-resolution levels (each halves the grid)"));
  p.iterations = r.integers("iterations", p.iterations, 0, 5000, "demons iterations per level, coarse to fine");
  if (p.iterations.size() != std::size_t(p.levels))
    r.fail("iterations", "needs one count per level (" + std::to_string(p.levels) + "), has " + std::to_string(p.iterations.size()));
  p.field_sigma_voxels =
      r.number("field_sigma_voxels", p.field_sigma_voxels, Range::closed(0, 10), "Gaussian regularisation of the field, voxels");
  p.update_sigma_voxels =
      r.number("update_sigma_voxels", p.update_sigma_voxels, Range::closed(0, 10), "Gaussian smoothing of each update, voxels (0: off)");
  p.max_step_voxels = r.number("max_step_voxels", p.max_step_voxels, Range::positive(), "largest update per iteration, voxels");
  p.mask_margin_mm = r.number("mask_margin_mm", p.mask_margin_mm, Range::closed(0, 50), "lung masks grown by this before masking");
  p.outside_hu = r.number("outside_hu", p.outside_hu, Range::closed(-1100, 3000), "value set outside the grown masks");
  p.histogram_match = r.boolean("histogram_match", p.histogram_match, "match the end CT's histogram to the start CT's");
  p.sdf_clamp_mm = r.number("sdf_clamp_mm", p.sdf_clamp_mm, Range::positive(), "masks only: signed distances clamped to +-this (mm)");
  return p;
}

namespace {

// The demons on two float volumes (fixed on the start grid): the field on the start grid.
RegisterResult demons(const Volume<float>& fixed_v, const Volume<float>& moving_v, const RegisterParams& p, bool histogram_match,
                      const RegisterInfoFn& info) {
  RegisterResult res;
  const auto& start_grid = fixed_v.grid;
  // The moving volume on the start grid (trilinear; clamped at its border) when its grid differs.
  Volume<float> moving_on_start;
  const Volume<float>* mv = &moving_v;
  if (!moving_v.grid.same_geometry(start_grid)) {
    moving_on_start = Volume<float>(start_grid);
    for (std::size_t k = 0; k < start_grid.size[2]; ++k)
      for (std::size_t j = 0; j < start_grid.size[1]; ++j)
        for (std::size_t i = 0; i < start_grid.size[0]; ++i)
          moving_on_start.at(i, j, k) = float(sample_trilinear(moving_v, start_grid.to_physical(double(i), double(j), double(k))));
    mv = &moving_on_start;
  }
  FloatImage::Pointer fixed = to_itk(fixed_v), moving = to_itk(*mv);
  if (histogram_match) {
    auto hm = itk::HistogramMatchingImageFilter<FloatImage, FloatImage>::New();
    hm->SetInput(moving);
    hm->SetReferenceImage(fixed);
    hm->SetNumberOfHistogramLevels(256);
    hm->SetNumberOfMatchPoints(15);
    hm->ThresholdAtMeanIntensityOn();
    hm->Update();
    moving = hm->GetOutput();
    moving->DisconnectPipeline();
  }
  using Demons = itk::DiffeomorphicDemonsRegistrationFilter<FloatImage, FloatImage, FieldImage>;
  auto demons = Demons::New();
  demons->SetUseGradientType(Demons::GradientType::Symmetric);
  demons->SetMaximumUpdateStepLength(p.max_step_voxels);
  demons->SetSmoothDisplacementField(p.field_sigma_voxels > 0);
  demons->SetStandardDeviations(std::max(p.field_sigma_voxels, 0.01));
  demons->SetSmoothUpdateField(p.update_sigma_voxels > 0);
  demons->SetUpdateFieldStandardDeviations(std::max(p.update_sigma_voxels, 0.01));
  demons->SetUseImageSpacing(true);
  auto obs = LevelObserver::New();
  obs->info = &info;
  demons->AddObserver(itk::IterationEvent(), obs);
  using MultiRes = itk::MultiResolutionPDEDeformableRegistration<FloatImage, FloatImage, FieldImage, float>;
  auto mr = MultiRes::New();
  mr->SetRegistrationFilter(demons);
  mr->SetNumberOfLevels(unsigned(p.levels));
  std::vector<unsigned> its(p.iterations.begin(), p.iterations.end());
  mr->SetNumberOfIterations(its.data());
  mr->SetFixedImage(fixed);
  mr->SetMovingImage(moving);
  auto sw = LevelSwitch::New();
  sw->obs = obs;
  sw->res = &res;
  mr->AddObserver(itk::IterationEvent(), sw);
  try {
    mr->Update();
  } catch (const itk::ExceptionObject& e) {
    throw NumericalError(std::string("register: the demons registration failed (") + e.GetDescription() + ")");
  }
  res.level_seconds.push_back(std::chrono::duration<double>(Clock::now() - sw->t0).count());
  res.level_rms_change.push_back(obs->last_rms);
  FieldImage::Pointer field = mr->GetOutput();
  res.u_mm = VectorVolume(start_grid);
  const auto* fp = field->GetBufferPointer();
  const std::size_t n = start_grid.voxel_count();
  if (field->GetLargestPossibleRegion().GetNumberOfPixels() != n) throw NumericalError("register: the field's grid is not the start CT's");
  bool finite = true;
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      res.u_mm.data[i][std::size_t(a)] = fp[i][a];
      finite &= std::isfinite(fp[i][a]);
    }
  if (!finite) throw NumericalError("register: the displacement field has non-finite values");
  return res;
}

// Mean |fixed - moving| over the start-grid voxels `keep` accepts (given the linear index and the
// fixed value), before and after moving by the field: res.mean_abs_intensity_{before,after}.
template <typename Keep>
void mean_abs_change(const Volume<float>& fixed, const Volume<float>& moving, RegisterResult& res, Keep keep) {
  double before = 0, after = 0, cnt = 0;
  const auto& g = fixed.grid;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const std::size_t l = g.linear(i, j, k);
        if (!keep(l, fixed.data[l])) continue;
        const Vec3d x = g.to_physical(double(i), double(j), double(k));
        const auto& u = res.u_mm.data[l];
        before += std::fabs(fixed.data[l] - sample_trilinear(moving, x));
        after += std::fabs(fixed.data[l] - sample_trilinear(moving, {x[0] + u[0], x[1] + u[1], x[2] + u[2]}));
        cnt += 1;
      }
  if (cnt > 0) {
    res.mean_abs_intensity_before = before / cnt;
    res.mean_abs_intensity_after = after / cnt;
  }
}

}  // namespace

RegisterResult register_ct(const CtVolume& start, const CtVolume& end, const LabelVolume& start_mask, const LabelVolume& end_mask,
                           const RegisterParams& p, const RegisterInfoFn& info) {
  if (!start_mask.data.empty() && !start_mask.grid.same_geometry(start.grid))
    throw UsageError("register: the start mask is not on the start CT's grid");
  if (!end_mask.data.empty() && !end_mask.grid.same_geometry(end.grid))
    throw UsageError("register: the end mask is not on the end CT's grid");
  RegisterResult res = demons(masked(start, start_mask, p.mask_margin_mm, p.outside_hu),
                              masked(end, end_mask, p.mask_margin_mm, p.outside_hu), p, p.histogram_match, info);
  // |start - end| inside the start mask, before and after warping the end CT by the field.
  auto as_float = [](const CtVolume& ct) {
    Volume<float> f(ct.grid);
    for (std::size_t i = 0; i < f.data.size(); ++i) f.data[i] = float(ct.data[i]);
    return f;
  };
  mean_abs_change(as_float(start), as_float(end), res,
                  [&](std::size_t l, float) { return start_mask.data.empty() || start_mask.data[l] != 0; });
  return res;
}

RegisterResult register_masks(const LabelVolume& start_mask, const LabelVolume& end_mask, const RegisterParams& p,
                              const RegisterInfoFn& info) {
  // The signed distance to each mask's surface (mm, negative inside), clamped to +-sdf_clamp_mm:
  // the demons then move each level set of the start onto the end's, a topology-preserving
  // correspondence of the two surfaces (and of the layers beneath them).
  auto sdf = [&](const LabelVolume& m) {
    auto d = signed_distance_mm(m);
    for (auto& v : d.data) v = float(std::clamp(double(v), -p.sdf_clamp_mm, p.sdf_clamp_mm));
    return d;
  };
  const auto fixed = sdf(start_mask);
  Volume<float> moving = sdf(end_mask);
  RegisterResult res = demons(fixed, moving, p, false, info);
  // |distance difference| in the band within 5 mm of the start surface.
  mean_abs_change(fixed, moving, res, [](std::size_t, float f) { return std::fabs(f) <= 5; });
  return res;
}

}  // namespace lungmps::seg
