#include "segmentation/itk_ops.hpp"

#include <itkBinaryFillholeImageFilter.h>
#include <itkBinaryMedianImageFilter.h>
#include <itkConnectedComponentImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkRelabelComponentImageFilter.h>
#include <itkSignedMaurerDistanceMapImageFilter.h>
#include <itkSmoothingRecursiveGaussianImageFilter.h>

#include <algorithm>

namespace lungmps::seg {

namespace {

template <typename T>
typename itk::Image<T, 3>::Pointer wrap(const Volume<T>& v) {
  using Img = itk::Image<T, 3>;
  auto img = Img::New();
  typename Img::RegionType region;
  typename Img::SpacingType sp;
  typename Img::PointType org;
  typename Img::DirectionType dir;
  for (int a = 0; a < 3; ++a) {
    region.SetSize(a, v.grid.size[a]);
    sp[a] = v.grid.spacing[a];
    org[a] = v.grid.origin[a];
    for (int b = 0; b < 3; ++b) dir(a, b) = v.grid.direction[a * 3 + b];
  }
  img->SetRegions(region);
  img->SetSpacing(sp);
  img->SetOrigin(org);
  img->SetDirection(dir);
  img->Allocate();
  std::copy(v.data.begin(), v.data.end(), img->GetBufferPointer());
  return img;
}

template <typename T, typename Img>
Volume<T> unwrap(const ImageGrid& g, Img* img) {
  Volume<T> v(g);
  const auto* p = img->GetBufferPointer();
  std::copy(p, p + g.voxel_count(), v.data.begin());
  return v;
}

}  // namespace

Components connected_components(const LabelVolume& mask, bool full) {
  using In = itk::Image<std::uint8_t, 3>;
  using Lab = itk::Image<std::uint32_t, 3>;
  auto cc = itk::ConnectedComponentImageFilter<In, Lab>::New();
  cc->SetInput(wrap(mask));
  cc->SetFullyConnected(full);
  auto rl = itk::RelabelComponentImageFilter<Lab, Lab>::New();
  rl->SetInput(cc->GetOutput());
  rl->Update();
  Components c;
  c.labels = unwrap<std::uint32_t>(mask.grid, rl->GetOutput());
  for (auto s : rl->GetSizeOfObjectsInPixels()) c.sizes.push_back(s);
  return c;
}

Volume<float> signed_distance_mm(const LabelVolume& mask) {
  using In = itk::Image<std::uint8_t, 3>;
  using Out = itk::Image<float, 3>;
  auto f = itk::SignedMaurerDistanceMapImageFilter<In, Out>::New();
  LabelVolume bin = mask;
  for (auto& x : bin.data) x = x ? 1 : 0;
  f->SetInput(wrap(bin));
  f->SetBackgroundValue(0);
  f->SetInsideIsPositive(false);
  f->SetSquaredDistance(false);
  f->SetUseImageSpacing(true);
  f->Update();
  return unwrap<float>(mask.grid, f->GetOutput());
}

LabelVolume fill_holes(const LabelVolume& mask) {
  using In = itk::Image<std::uint8_t, 3>;
  LabelVolume bin = mask;
  for (auto& x : bin.data) x = x ? 1 : 0;
  auto f = itk::BinaryFillholeImageFilter<In>::New();
  f->SetInput(wrap(bin));
  f->SetForegroundValue(1);
  f->SetFullyConnected(false);
  f->Update();
  return unwrap<std::uint8_t>(mask.grid, f->GetOutput());
}

LabelVolume binary_median(const LabelVolume& mask, int radius) {
  using In = itk::Image<std::uint8_t, 3>;
  LabelVolume bin = mask;
  for (auto& x : bin.data) x = x ? 1 : 0;
  auto f = itk::BinaryMedianImageFilter<In, In>::New();
  In::SizeType r;
  r.Fill(radius);
  f->SetRadius(r);
  f->SetForegroundValue(1);
  f->SetBackgroundValue(0);
  f->SetInput(wrap(bin));
  f->Update();
  return unwrap<std::uint8_t>(mask.grid, f->GetOutput());
}

Volume<float> gaussian_smooth(const Volume<float>& v, double sigma_mm) {
  using Img = itk::Image<float, 3>;
  auto f = itk::SmoothingRecursiveGaussianImageFilter<Img, Img>::New();
  f->SetInput(wrap(v));
  f->SetSigma(sigma_mm);
  f->Update();
  return unwrap<float>(v.grid, f->GetOutput());
}

}  // namespace lungmps::seg
