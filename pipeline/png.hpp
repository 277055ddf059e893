#pragma once
// A minimal RGB PNG writer (zlib) and quick-look images of CT slices with label overlays, so
// each stage leaves a picture a person can check at a glance.
#include <cstdint>
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // row-major, top row first
  RgbImage() = default;
  RgbImage(int w, int h, std::uint8_t fill = 0) : width(w), height(h), rgb(std::size_t(w) * std::size_t(h) * 3, fill) {}
  void set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b);
};

void write_png(const std::string& path, const RgbImage& img);  // throws InputError

// Colour of a label in overlays (1 right lung, 2 left lung, 3 airways, 4 tumor, others).
void label_colour(std::uint8_t l, std::uint8_t* rgb);

// Axial, coronal and sagittal slices through `centre_mm`, side by side, displayed in the patient
// frame (radiological convention: patient right on the image left; anterior up in axial,
// superior up in coronal/sagittal), resampled to `pixel_mm`, lung window, labels as outlines.
RgbImage ct_label_montage(const CtVolume* ct, const LabelVolume* labels, const Vec3d& centre_mm, double pixel_mm = 1.0);

}  // namespace lungmps
