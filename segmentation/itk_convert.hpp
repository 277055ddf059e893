#pragma once
// Plain volumes <-> ITK images, keeping the physical frame (origin, spacing, direction). Included
// only by the two ITK translation units (image_io.cpp, itk_ops.cpp).
#include <itkImage.h>

#include <algorithm>

#include "particles/grid.hpp"

namespace lungmps::seg {

template <typename T>
using Image3 = itk::Image<T, 3>;

template <typename T, typename ImgPtr>
inline Volume<T> from_itk(const ImgPtr& img) {
  Volume<T> v;
  const auto region = img->GetLargestPossibleRegion();
  for (int a = 0; a < 3; ++a) {
    v.grid.size[a] = region.GetSize()[a];
    v.grid.spacing[a] = img->GetSpacing()[a];
    v.grid.origin[a] = img->GetOrigin()[a];
    for (int b = 0; b < 3; ++b) v.grid.direction[a * 3 + b] = img->GetDirection()(a, b);
  }
  const auto* p = img->GetBufferPointer();
  v.data.assign(p, p + v.grid.voxel_count());
  return v;
}

template <typename T>
inline typename Image3<T>::Pointer to_itk(const Volume<T>& v) {
  auto img = Image3<T>::New();
  typename Image3<T>::RegionType region;
  typename Image3<T>::SpacingType sp;
  typename Image3<T>::PointType org;
  typename Image3<T>::DirectionType dir;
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

}  // namespace lungmps::seg
