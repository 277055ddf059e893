#include "pipeline/compare/mesh_metrics.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace lungmps {

namespace {

using P = std::array<double, 3>;
P sub(const P& a, const P& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double dot(const P& a, const P& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
P point(const Surface& s, std::int64_t i) { return {s.x[std::size_t(i)], s.y[std::size_t(i)], s.z[std::size_t(i)]}; }

// The squared distance from p to triangle abc: the closest point by the Voronoi regions of the
// vertices, edges and face (Ericson, Real-Time Collision Detection, 5.1.5).
double triangle_distance2(const P& p, const P& a, const P& b, const P& c) {
  auto d2 = [&](const P& q) {
    const P e = sub(p, q);
    return dot(e, e);
  };
  auto along = [&](const P& o, const P& e, double t) { return P{o[0] + t * e[0], o[1] + t * e[1], o[2] + t * e[2]}; };
  const P ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const double d1 = dot(ab, ap), e1 = dot(ac, ap);
  if (d1 <= 0 && e1 <= 0) return d2(a);
  const P bp = sub(p, b);
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return d2(b);
  const double vc = d1 * d4 - d3 * e1;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return d2(along(a, ab, d1 / (d1 - d3)));
  const P cp = sub(p, c);
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return d2(c);
  const double vb = d5 * e1 - d1 * d6;
  if (vb <= 0 && e1 >= 0 && d6 <= 0) return d2(along(a, ac, e1 / (e1 - d6)));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return d2(along(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6))));
  const double den = 1 / (va + vb + vc), v = vb * den, w = vc * den;
  return d2({a[0] + ab[0] * v + ac[0] * w, a[1] + ab[1] * v + ac[1] * w, a[2] + ab[2] * v + ac[2] * w});
}

}  // namespace

double mesh_volume_ml(const Surface& s) {
  double v6 = 0;
  for (std::size_t t = 0; t + 2 < s.triangles.size(); t += 3) {
    const P a = point(s, s.triangles[t]), b = point(s, s.triangles[t + 1]), c = point(s, s.triangles[t + 2]);
    v6 += a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) + a[2] * (b[0] * c[1] - b[1] * c[0]);
  }
  return std::fabs(v6) / 6 / 1000;  // mm^3 -> ml
}

std::vector<double> distance_to_mesh(const Surface& from, const Surface& to) {
  std::vector<double> out(from.x.size(), std::numeric_limits<double>::infinity());
  const std::size_t nt = to.triangles.size() / 3;
  if (!nt || from.x.empty()) return out;
  // Cells of about two mean edge lengths; each triangle is listed in every cell its bounding box meets.
  P lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < to.x.size(); ++i) {
    const P p = point(to, std::int64_t(i));
    for (int a = 0; a < 3; ++a) {
      lo[std::size_t(a)] = std::min(lo[std::size_t(a)], p[std::size_t(a)]);
      hi[std::size_t(a)] = std::max(hi[std::size_t(a)], p[std::size_t(a)]);
    }
  }
  double edge = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const P e = sub(point(to, to.triangles[3 * t + 1]), point(to, to.triangles[3 * t]));
    edge += std::sqrt(dot(e, e));
  }
  const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-9});
  const double cell = std::max({2 * edge / double(nt), extent / 256, 1e-9});
  long dims[3];
  for (int a = 0; a < 3; ++a) dims[a] = long((hi[std::size_t(a)] - lo[std::size_t(a)]) / cell) + 1;
  auto cell_of = [&](double v, int a) { return std::clamp(long(std::floor((v - lo[std::size_t(a)]) / cell)), 0L, dims[a] - 1); };
  std::vector<std::uint32_t> start(std::size_t(dims[0] * dims[1] * dims[2]) + 1, 0), items;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<std::uint32_t> fill;
    if (pass == 1) {
      for (std::size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
      items.resize(start.back());
      fill.assign(start.begin(), start.end() - 1);
    }
    for (std::size_t t = 0; t < nt; ++t) {
      long c0[3], c1[3];
      for (int a = 0; a < 3; ++a) {
        double mn = 1e300, mx = -1e300;
        for (int k = 0; k < 3; ++k) {
          const double v = point(to, to.triangles[3 * t + std::size_t(k)])[std::size_t(a)];
          mn = std::min(mn, v);
          mx = std::max(mx, v);
        }
        c0[a] = cell_of(mn, a);
        c1[a] = cell_of(mx, a);
      }
      for (long z = c0[2]; z <= c1[2]; ++z)
        for (long y = c0[1]; y <= c1[1]; ++y)
          for (long x = c0[0]; x <= c1[0]; ++x) {
            const auto k = std::size_t(x + dims[0] * (y + dims[1] * z));
            if (pass == 0) ++start[k + 1];
            else items[fill[k]++] = std::uint32_t(t);
          }
    }
  }
  // For each point: search shells of cells outwards until the best distance found is below the
  // distance to the next shell's nearest face. (The nearest triangle is among those seen either way,
  // so the bound only decides how soon the search stops, never the distance it returns.)
#pragma omp parallel for schedule(dynamic, 256)
  for (long q = 0; q < long(from.x.size()); ++q) {
    const P p = point(from, q);
    long c[3];
    double outside2 = 0;                                     // the squared distance from p to the grid's box
    double inner = std::numeric_limits<double>::infinity();  // from p to the nearest face of its own cell
    for (int a = 0; a < 3; ++a) {
      c[a] = cell_of(p[std::size_t(a)], a);
      const double d = std::max({lo[std::size_t(a)] - p[std::size_t(a)], 0.0, p[std::size_t(a)] - hi[std::size_t(a)]});
      outside2 += d * d;
      const double c_lo = lo[std::size_t(a)] + double(c[a]) * cell;
      inner = std::min({inner, p[std::size_t(a)] - c_lo, c_lo + cell - p[std::size_t(a)]});
    }
    if (outside2 > 0 || !(inner > 0)) inner = 0;  // outside the grid (its cell clamped) or on a face
    double best2 = std::numeric_limits<double>::infinity();
    const long max_r = std::max({dims[0], dims[1], dims[2]});
    auto visit = [&](long x, long y, long z) {
      if (x < 0 || y < 0 || z < 0 || x >= dims[0] || y >= dims[1] || z >= dims[2]) return;
      const auto k = std::size_t(x + dims[0] * (y + dims[1] * z));
      for (auto e = start[k]; e < start[k + 1]; ++e) {
        const std::size_t t = items[e];
        best2 = std::min(best2, triangle_distance2(p, point(to, to.triangles[3 * t]), point(to, to.triangles[3 * t + 1]),
                                                   point(to, to.triangles[3 * t + 2])));
      }
    };
    for (long r = 0; r <= max_r; ++r) {
      // The shell of cells at Chebyshev distance r: whole rows on its two z faces and two y faces,
      // the two end cells of every other row.
      for (long z = c[2] - r; z <= c[2] + r; ++z)
        for (long y = c[1] - r; y <= c[1] + r; ++y) {
          if (std::labs(z - c[2]) == r || std::labs(y - c[1]) == r) {
            for (long x = c[0] - r; x <= c[0] + r; ++x) visit(x, y, z);
          } else {
            visit(c[0] - r, y, z);
            if (r > 0) visit(c[0] + r, y, z);
          }
        }
      // Every triangle not yet seen lies beyond the shell: further from p than r cells plus p's
      // distance to its own cell's faces (and than the box, for a point outside it).
      const double reach = std::max(double(r) * cell + inner, std::sqrt(outside2));
      if (best2 <= reach * reach) break;
    }
    out[std::size_t(q)] = std::sqrt(best2);
  }
  return out;
}

}  // namespace lungmps
