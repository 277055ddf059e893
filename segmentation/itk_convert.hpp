#pragma once
// Plain volumes <-> ITK images, keeping the physical frame (origin, spacing, direction). Included
// only by the two ITK translation units (image_io.cpp, itk_ops.cpp).
#include <itkImage.h>

#include <algorithm>

#include "particles/grid.hpp"

namespace lungmps::seg {

template <typename T>
using Image3 = itk::Image<T, 3>;

// The physical frame (size, spacing, origin, direction) of an ITK image.
template <typename ImgPtr>
inline ImageGrid grid_of(const ImgPtr& img) {
  ImageGrid g;
  const auto region = img->GetLargestPossibleRegion();
  for (int a = 0; a < 3; ++a) {
    g.size[a] = region.GetSize()[a];
    g.spacing[a] = img->GetSpacing()[a];
    g.origin[a] = img->GetOrigin()[a];
    for (int b = 0; b < 3; ++b) g.direction[a * 3 + b] = img->GetDirection()(a, b);
  }
  return g;
}

// A new ITK image with the frame of g, allocated.
template <typename Image>
inline typename Image::Pointer allocate_like(const ImageGrid& g) {
  auto img = Image::New();
  typename Image::RegionType region;
  typename Image::SpacingType sp;
  typename Image::PointType org;
  typename Image::DirectionType dir;
  for (int a = 0; a < 3; ++a) {
    region.SetSize(a, g.size[a]);
    sp[a] = g.spacing[a];
    org[a] = g.origin[a];
    for (int b = 0; b < 3; ++b) dir(a, b) = g.direction[a * 3 + b];
  }
  img->SetRegions(region);
  img->SetSpacing(sp);
  img->SetOrigin(org);
  img->SetDirection(dir);
  img->Allocate();
  return img;
}

template <typename T, typename ImgPtr>
inline Volume<T> from_itk(const ImgPtr& img) {
  Volume<T> v;
  v.grid = grid_of(img);
  const auto* p = img->GetBufferPointer();
  v.data.assign(p, p + v.grid.voxel_count());
  return v;
}

template <typename T>
inline typename Image3<T>::Pointer to_itk(const Volume<T>& v) {
  auto img = allocate_like<Image3<T>>(v.grid);
  std::copy(v.data.begin(), v.data.end(), img->GetBufferPointer());
  return img;
}

}  // namespace lungmps::seg
