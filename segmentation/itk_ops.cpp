#include "segmentation/itk_ops.hpp"
#include "segmentation/itk_convert.hpp"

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

Components connected_components(const LabelVolume& mask, bool full) {
  using In = itk::Image<std::uint8_t, 3>;
  using Lab = itk::Image<std::uint32_t, 3>;
  auto cc = itk::ConnectedComponentImageFilter<In, Lab>::New();
  cc->SetInput(to_itk(mask));
  cc->SetFullyConnected(full);
  auto rl = itk::RelabelComponentImageFilter<Lab, Lab>::New();
  rl->SetInput(cc->GetOutput());
  rl->Update();
  Components c;
  c.labels = from_itk<std::uint32_t>(rl->GetOutput());
  for (auto s : rl->GetSizeOfObjectsInPixels()) c.sizes.push_back(s);
  return c;
}

Volume<float> signed_distance_mm(const LabelVolume& mask) {
  using In = itk::Image<std::uint8_t, 3>;
  using Out = itk::Image<float, 3>;
  auto f = itk::SignedMaurerDistanceMapImageFilter<In, Out>::New();
  LabelVolume bin = mask;
  for (auto& x : bin.data) x = x ? 1 : 0;
  f->SetInput(to_itk(bin));
  f->SetBackgroundValue(0);
  f->SetInsideIsPositive(false);
  f->SetSquaredDistance(false);
  f->SetUseImageSpacing(true);
  f->Update();
  return from_itk<float>(f->GetOutput());
}

LabelVolume fill_holes(const LabelVolume& mask) {
  using In = itk::Image<std::uint8_t, 3>;
  LabelVolume bin = mask;
  for (auto& x : bin.data) x = x ? 1 : 0;
  auto f = itk::BinaryFillholeImageFilter<In>::New();
  f->SetInput(to_itk(bin));
  f->SetForegroundValue(1);
  f->SetFullyConnected(false);
  f->Update();
  return from_itk<std::uint8_t>(f->GetOutput());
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
  f->SetInput(to_itk(bin));
  f->Update();
  return from_itk<std::uint8_t>(f->GetOutput());
}

Volume<float> gaussian_smooth(const Volume<float>& v, double sigma_mm) {
  using Img = itk::Image<float, 3>;
  auto f = itk::SmoothingRecursiveGaussianImageFilter<Img, Img>::New();
  f->SetInput(to_itk(v));
  f->SetSigma(sigma_mm);
  f->Update();
  return from_itk<float>(f->GetOutput());
}

}  // namespace lungmps::seg
