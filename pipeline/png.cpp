#include "pipeline/png.hpp"

#include <zlib.h>

#include <algorithm>
#include <cmath>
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

namespace {
void put32(std::vector<std::uint8_t>& v, std::uint32_t x) {
  for (int s = 24; s >= 0; s -= 8) v.push_back(std::uint8_t(x >> s));
}
void chunk(std::ofstream& f, const char* type, const std::vector<std::uint8_t>& data) {
  std::vector<std::uint8_t> buf;
  put32(buf, std::uint32_t(data.size()));
  buf.insert(buf.end(), type, type + 4);
  buf.insert(buf.end(), data.begin(), data.end());
  const std::uint32_t crc = std::uint32_t(crc32(0, buf.data() + 4, uInt(buf.size() - 4)));
  put32(buf, crc);
  f.write(reinterpret_cast<const char*>(buf.data()), std::streamsize(buf.size()));
}
}  // namespace

void write_png(const std::string& path, const RgbImage& img) {
  std::vector<std::uint8_t> raw;
  raw.reserve(std::size_t(img.height) * (std::size_t(img.width) * 3 + 1));
  for (int y = 0; y < img.height; ++y) {
    raw.push_back(0);
    const auto* row = &img.rgb[std::size_t(y) * std::size_t(img.width) * 3];
    raw.insert(raw.end(), row, row + std::size_t(img.width) * 3);
  }
  uLongf zn = compressBound(uLong(raw.size()));
  std::vector<std::uint8_t> z(zn);
  if (compress2(z.data(), &zn, raw.data(), uLong(raw.size()), 6) != Z_OK) throw InputError(path + ": PNG compression failed");
  z.resize(zn);
  std::ofstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot write");
  const std::uint8_t sig[8] = {137, 80, 78, 71, 13, 10, 26, 10};
  f.write(reinterpret_cast<const char*>(sig), 8);
  std::vector<std::uint8_t> ihdr;
  put32(ihdr, std::uint32_t(img.width));
  put32(ihdr, std::uint32_t(img.height));
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});
  chunk(f, "IHDR", ihdr);
  chunk(f, "IDAT", z);
  chunk(f, "IEND", {});
  if (!f) throw InputError(path + ": write failed");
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
  return img;
}

}  // namespace lungmps
