#include "pipeline/report/png.hpp"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "particles/error.hpp"

namespace lungmps {

void RgbImage::set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  if (x < 0 || y < 0 || x >= width || y >= height) return;
  auto* p = &rgb[(std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3];
  p[0] = r;
  p[1] = g;
  p[2] = b;
}

void write_png(const std::string& path, const RgbImage& img) {
  // cairo's PNG writer (libpng) on an image surface of the pixels (RGB24: 0x00RRGGBB per pixel).
  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_RGB24, img.width, img.height);
  if (cairo_surface_status(surf) != CAIRO_STATUS_SUCCESS) {
    cairo_surface_destroy(surf);
    throw InputError(path + ": cannot make a " + std::to_string(img.width) + " x " + std::to_string(img.height) + " image");
  }
  cairo_surface_flush(surf);
  unsigned char* data = cairo_image_surface_get_data(surf);
  const int stride = cairo_image_surface_get_stride(surf);
  for (int y = 0; y < img.height; ++y) {
    auto* row = reinterpret_cast<std::uint32_t*>(data + std::size_t(y) * std::size_t(stride));
    const auto* src = &img.rgb[std::size_t(y) * std::size_t(img.width) * 3];
    for (int x = 0; x < img.width; ++x)
      row[x] = (std::uint32_t(src[3 * x]) << 16) | (std::uint32_t(src[3 * x + 1]) << 8) | std::uint32_t(src[3 * x + 2]);
  }
  cairo_surface_mark_dirty(surf);
  const auto st = cairo_surface_write_to_png(surf, path.c_str());
  cairo_surface_destroy(surf);
  if (st != CAIRO_STATUS_SUCCESS) throw InputError(path + ": cannot write (" + cairo_status_to_string(st) + ")");
}

void label_colour(std::uint8_t l, std::uint8_t* c) {
  static const std::uint8_t t[6][3] = {{0, 0, 0}, {60, 160, 255}, {80, 230, 80}, {255, 220, 40}, {255, 50, 50}, {220, 80, 220}};
  const auto* s = t[std::min<int>(l, 5)];
  c[0] = s[0];
  c[1] = s[1];
  c[2] = s[2];
}

RgbImage ct_label_montage(const CtVolume* ct, const LabelVolume* labels, const Vec3d& c, double px) {
  const ImageGrid& g = ct ? ct->grid : labels->grid;
  // Physical extent of the volume (bounding box of its corners).
  Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (int corner = 0; corner < 8; ++corner) {
    const auto p = g.to_physical((corner & 1) ? double(g.size[0]) - 1 : 0, (corner & 2) ? double(g.size[1]) - 1 : 0,
                                 (corner & 4) ? double(g.size[2]) - 1 : 0);
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  }
  const int nx = int((hi[0] - lo[0]) / px) + 1, ny = int((hi[1] - lo[1]) / px) + 1, nz = int((hi[2] - lo[2]) / px) + 1;
  // Panels: axial (x right->left across, y anterior->posterior down), coronal (x across, z down from top),
  // sagittal (y anterior->posterior across, z down from top).
  const int gap = 4, W = nx + gap + nx + gap + ny, H = std::max(ny, nz);
  RgbImage img(W, H, 0);
  auto sample = [&](const Vec3d& p, std::int16_t* hu, std::uint8_t* lab) {
    std::size_t lin;
    if (!g.nearest_voxel(p, &lin)) return false;
    *hu = ct ? ct->data[lin] : std::int16_t(-1000);
    *lab = labels ? labels->data[lin] : 0;
    return true;
  };
  auto panel = [&](int x0, int w, int h, auto point_of) {
    std::vector<std::uint8_t> labs(std::size_t(w) * std::size_t(h), 0);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        std::int16_t hu;
        std::uint8_t lab;
        if (!sample(point_of(u, v), &hu, &lab)) continue;
        const double t = std::clamp((hu + 1350.0) / 1500.0, 0.0, 1.0);  // lung window W1500 L-600
        const auto grey = std::uint8_t(255 * t);
        img.set(x0 + u, v, grey, grey, grey);
        labs[std::size_t(v) * std::size_t(w) + std::size_t(u)] = lab;
        if (!ct && lab) {
          std::uint8_t col[3];
          label_colour(lab, col);
          img.set(x0 + u, v, col[0] / 2, col[1] / 2, col[2] / 2);
        }
      }
    for (int v = 1; v + 1 < h; ++v)
      for (int u = 1; u + 1 < w; ++u) {
        const auto l = labs[std::size_t(v) * std::size_t(w) + std::size_t(u)];
        if (!l) continue;
        const bool edge = labs[std::size_t(v) * std::size_t(w) + std::size_t(u + 1)] != l ||
                          labs[std::size_t(v) * std::size_t(w) + std::size_t(u - 1)] != l ||
                          labs[std::size_t(v + 1) * std::size_t(w) + std::size_t(u)] != l ||
                          labs[std::size_t(v - 1) * std::size_t(w) + std::size_t(u)] != l;
        if (edge) {
          std::uint8_t col[3];
          label_colour(l, col);
          img.set(x0 + u, v, col[0], col[1], col[2]);
        }
      }
  };
  panel(0, nx, ny, [&](int u, int v) { return Vec3d{lo[0] + u * px, lo[1] + v * px, c[2]}; });
  panel(nx + gap, nx, nz, [&](int u, int v) { return Vec3d{lo[0] + u * px, c[1], hi[2] - v * px}; });
  panel(2 * (nx + gap), ny, nz, [&](int u, int v) { return Vec3d{c[0], lo[1] + u * px, hi[2] - v * px}; });
  std::vector<std::uint8_t> present;
  if (labels) {
    std::vector<bool> seen(256, false);
    for (auto l : labels->data) seen[l] = true;
    for (int l = 1; l < 256; ++l)
      if (seen[std::size_t(l)]) present.push_back(std::uint8_t(l));
  }
  char t[3][64];
  std::snprintf(t[0], sizeof t[0], "axial, z = %.1f mm", c[2]);
  std::snprintf(t[1], sizeof t[1], "coronal, y = %.1f mm", c[1]);
  std::snprintf(t[2], sizeof t[2], "sagittal, x = %.1f mm", c[0]);
  return annotate_montage(img,
                          {{0, nx, ny, t[0], "R", "L", "A", "P"},
                           {nx + gap, nx, nz, t[1], "R", "L", "S", "I"},
                           {2 * (nx + gap), ny, nz, t[2], "A", "P", "S", "I"}},
                          px, present);
}

RgbImage annotate_montage(const RgbImage& raw, const std::vector<MontagePanel>& panels, double mm_per_pixel,
                          const std::vector<std::uint8_t>& labels) {
  // Scaled up (nearest) to at least 960 pixels across, a title strip above and a legend strip below.
  const int k = std::max(1, int(std::ceil(960.0 / std::max(1, raw.width))));
  const int top = 28, bottom = 34, W = raw.width * k, H = raw.height * k + top + bottom;
  RgbImage out(W, H, 0);
  for (int y = 0; y < raw.height * k; ++y)
    for (int x = 0; x < W; ++x) {
      const auto* p = &raw.rgb[(std::size_t(y / k) * std::size_t(raw.width) + std::size_t(x / k)) * 3];
      out.set(x, y + top, p[0], p[1], p[2]);
    }
  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_RGB24, W, H);
  unsigned char* data = cairo_image_surface_get_data(surf);
  const int stride = cairo_image_surface_get_stride(surf);
  auto sync = [&](bool to_cairo) {
    cairo_surface_flush(surf);
    for (int y = 0; y < H; ++y) {
      auto* row = reinterpret_cast<std::uint32_t*>(data + std::size_t(y) * std::size_t(stride));
      auto* px = &out.rgb[std::size_t(y) * std::size_t(W) * 3];
      for (int x = 0; x < W; ++x) {
        if (to_cairo) {
          row[x] = (std::uint32_t(px[3 * x]) << 16) | (std::uint32_t(px[3 * x + 1]) << 8) | std::uint32_t(px[3 * x + 2]);
        } else {
          px[3 * x] = std::uint8_t(row[x] >> 16), px[3 * x + 1] = std::uint8_t(row[x] >> 8), px[3 * x + 2] = std::uint8_t(row[x]);
        }
      }
    }
    cairo_surface_mark_dirty(surf);
  };
  sync(true);
  cairo_t* cr = cairo_create(surf);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  // Text in a colour, outlined in black where it lies over the image (readable on light tissue too).
  auto text = [&](double x, double y, const std::string& s, double size, double r, double g, double b, double anchor = 0,
                  bool outline = false) {
    cairo_set_font_size(cr, size);
    cairo_text_extents_t e;
    cairo_text_extents(cr, s.c_str(), &e);
    cairo_move_to(cr, x - anchor * e.x_advance, y);
    if (outline) {
      cairo_text_path(cr, s.c_str());
      cairo_set_source_rgb(cr, 0, 0, 0);
      cairo_set_line_width(cr, 3);
      cairo_stroke_preserve(cr);
      cairo_set_source_rgb(cr, r, g, b);
      cairo_fill(cr);
    } else {
      cairo_set_source_rgb(cr, r, g, b);
      cairo_show_text(cr, s.c_str());
    }
  };
  for (const auto& p : panels) {
    const double x0 = p.x * k, w = p.w * k, h = p.h * k;
    text(x0 + 4, 19, p.title, 14, 1, 1, 1);
    // Orientation letters on the panel's edges (patient frame; radiological: the patient's right on the left).
    text(x0 + 5, top + h / 2 + 6, p.left, 17, 1, 0.85, 0.2, 0, true);
    text(x0 + w - 5, top + h / 2 + 6, p.right, 17, 1, 0.85, 0.2, 1, true);
    text(x0 + w / 2, top + 19, p.up, 17, 1, 0.85, 0.2, 0.5, true);
    text(x0 + w / 2, top + h - 6, p.down, 17, 1, 0.85, 0.2, 0.5, true);
  }
  // A scale bar under the first panel: the largest of 10, 20, 50, 100 mm under half its width.
  double bar = 10;
  for (double b : {20.0, 50.0, 100.0})
    if (b / mm_per_pixel * k < 0.5 * panels.front().w * k) bar = b;
  const double by = top + raw.height * k + 17, bx = 8, blen = bar / mm_per_pixel * k;
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_set_line_width(cr, 3);
  cairo_move_to(cr, bx, by);
  cairo_line_to(cr, bx + blen, by);
  cairo_stroke(cr);
  char bl[32];
  std::snprintf(bl, sizeof bl, "%.0f mm", bar);
  text(bx + blen + 8, by + 5, bl, 13, 1, 1, 1);
  // The legend: each label drawn, its colour and name.
  double lx = bx + blen + 80;
  static const char* names[] = {"", "right lung", "left lung", "airways", "tumor"};
  for (auto l : labels) {
    std::uint8_t col[3];
    label_colour(l, col);
    cairo_set_source_rgb(cr, col[0] / 255.0, col[1] / 255.0, col[2] / 255.0);
    cairo_rectangle(cr, lx, by - 7, 14, 14);
    cairo_fill(cr);
    const std::string name = l <= 4 ? names[l] : "label " + std::to_string(l);
    text(lx + 19, by + 5, name, 13, 1, 1, 1);
    cairo_text_extents_t e;
    cairo_text_extents(cr, name.c_str(), &e);
    lx += 19 + e.x_advance + 18;
  }
  cairo_destroy(cr);
  sync(false);
  cairo_surface_destroy(surf);
  return out;
}

}  // namespace lungmps
