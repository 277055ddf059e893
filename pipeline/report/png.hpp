#pragma once
// RGB images written as PNG (cairo) and quick-look images of CT slices with label overlays, so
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
// superior up in coronal/sagittal), resampled to `pixel_mm`, lung window, labels as outlines;
// annotated (annotate_montage): each panel's plane and slice position, its orientation letters, a
// scale bar, the legend of the labels present.
RgbImage ct_label_montage(const CtVolume* ct, const LabelVolume* labels, const Vec3d& centre_mm, double pixel_mm = 1.0);

// A panel of a montage: its columns [x, x + w) and height h in pixels, its title, and the patient
// directions at its left, right, top and bottom edges (R/L, A/P, S/I).
struct MontagePanel {
  int x = 0, w = 0, h = 0;
  std::string title, left, right, up, down;
};
// The montage scaled up to at least 960 pixels across, a strip above with each panel's title and a
// strip below with a scale bar (10-100 mm, of mm_per_pixel) and the legend of `labels`; the
// orientation letters on each panel's edges.
RgbImage annotate_montage(const RgbImage& raw, const std::vector<MontagePanel>& panels, double mm_per_pixel,
                          const std::vector<std::uint8_t>& labels);

}  // namespace lungmps
