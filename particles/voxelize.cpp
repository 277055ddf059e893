#include "particles/voxelize.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>

#include "particles/error.hpp"
#include "particles/labels.hpp"

namespace lungmps {

namespace {

// Lattice node (a,b,c) -> physical centre: corner of voxel 0 + D * S * (a+0.5, b+0.5, c+0.5).
struct Lattice {
  const ImageGrid& g;
  double S;
  std::array<std::size_t, 3> n;
  Vec3d corner_index;  // continuous index of the voxel-0 corner: (-0.5, -0.5, -0.5)
  Vec3d centre(std::size_t a, std::size_t b, std::size_t c) const {
    return g.to_physical(-0.5 + S * (double(a) + 0.5) / g.spacing[0], -0.5 + S * (double(b) + 0.5) / g.spacing[1],
                         -0.5 + S * (double(c) + 0.5) / g.spacing[2]);
  }
  // Continuous lattice coordinate of a physical point (node centres at integers).
  Vec3d coord(const Vec3d& p) const {
    const auto idx = g.to_index(p);
    return {(idx[0] + 0.5) * g.spacing[0] / S - 0.5, (idx[1] + 0.5) * g.spacing[1] / S - 0.5, (idx[2] + 0.5) * g.spacing[2] / S - 0.5};
  }
  std::size_t linear(std::size_t a, std::size_t b, std::size_t c) const { return a + n[0] * (b + n[1] * c); }
};

// The label at a continuous index. A node that lies on a face, edge or corner between voxels (a
// lattice of twice the voxel pitch from the image corner puts every node there) takes the most
// frequent label of the 2, 4 or 8 voxels around it; a tie between tissue and background goes to
// tissue on the even nodes of the lattice's checkerboard and to background on the odd ones, so
// that neither the volume nor the position is biased (rounding half away from zero moved every
// particle half a voxel against the tissue; tissue on every tie added 2-3 % of volume).
std::uint8_t label_at_centre(const LabelVolume& labels, const Vec3d& idx, bool even_node) {
  const auto& g = labels.grid;
  long lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double f = idx[a] - std::floor(idx[a]);
    if (std::fabs(f - 0.5) < 1e-6) {
      lo[a] = long(std::floor(idx[a]));
      hi[a] = lo[a] + 1;
    } else {
      lo[a] = hi[a] = std::lround(idx[a]);
    }
  }
  std::uint8_t cand[8];
  int nc = 0;
  for (long k = lo[2]; k <= hi[2]; ++k)
    for (long j = lo[1]; j <= hi[1]; ++j)
      for (long i = lo[0]; i <= hi[0]; ++i)
        if (g.inside(i, j, k)) cand[nc++] = labels.data[g.linear(std::size_t(i), std::size_t(j), std::size_t(k))];
  std::uint8_t best = 0;
  int best_n = 0;
  for (int p = 0; p < nc; ++p) {
    int cnt = 0;
    for (int q = 0; q < nc; ++q) cnt += cand[q] == cand[p];
    const bool better = cnt > best_n || (cnt == best_n && cand[p] != 0 && (best == 0 || cand[p] < best));
    if (better) {
      best = cand[p];
      best_n = cnt;
    }
  }
  if (best != 0 && !even_node) {
    int background = 0;
    for (int q = 0; q < nc; ++q) background += cand[q] == 0;
    if (background == best_n) return 0;
  }
  return best;
}

}  // namespace

bool kept_label(std::uint8_t l, const std::vector<std::uint8_t>& keep) {
  if (l == 0) return false;
  if (keep.empty()) return l != 3;
  return std::find(keep.begin(), keep.end(), l) != keep.end();
}

std::array<std::size_t, 3> lattice_size(const ImageGrid& g, double S) {
  std::array<std::size_t, 3> n;
  for (int a = 0; a < 3; ++a) n[a] = std::max<std::size_t>(1, std::size_t(std::floor(double(g.size[a]) * g.spacing[a] / S + 1e-9)));
  return n;
}

TrilinearCell trilinear_cell(const ImageGrid& g, const Vec3d& p) {
  const auto idx = g.to_index(p);
  double f[3];
  long i0[3];
  for (int a = 0; a < 3; ++a) {
    const double c = std::clamp(idx[a], 0.0, double(g.size[a] - 1));
    i0[a] = std::min(long(std::floor(c)), long(g.size[a]) - 2);
    if (g.size[a] < 2) i0[a] = 0;
    f[a] = g.size[a] < 2 ? 0 : c - double(i0[a]);
  }
  TrilinearCell cell;
  int q = 0;
  for (int dz = 0; dz < 2; ++dz)
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx, ++q) {
        const long a = std::min(i0[0] + dx, long(g.size[0]) - 1), b = std::min(i0[1] + dy, long(g.size[1]) - 1),
                   c = std::min(i0[2] + dz, long(g.size[2]) - 1);
        cell.weight[q] = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
        cell.voxel[q] = g.linear(std::size_t(a), std::size_t(b), std::size_t(c));
      }
  return cell;
}

double sample_trilinear(const Volume<float>& v, const Vec3d& p) {
  const auto cell = trilinear_cell(v.grid, p);
  double s = 0;
  for (int q = 0; q < 8; ++q) s += cell.weight[q] * v.data[cell.voxel[q]];
  return s;
}

ParticleSet voxelize(const LabelVolume& labels, const VoxelizeOptions& opt, const Volume<float>* sdf) {
  const auto& g = labels.grid;
  const double S = opt.spacing_mm;
  Lattice L{g, S, lattice_size(g, S), {-0.5, -0.5, -0.5}};
  const std::size_t nn = L.n[0] * L.n[1] * L.n[2];
  std::vector<std::uint8_t> node_label(nn, 0);

  if (opt.rule == LabelRule::centre) {
#pragma omp parallel for schedule(static)
    for (long c = 0; c < long(L.n[2]); ++c)
      for (std::size_t b = 0; b < L.n[1]; ++b)
        for (std::size_t a = 0; a < L.n[0]; ++a) {
          const auto idx = g.to_index(L.centre(a, b, std::size_t(c)));
          const auto l = label_at_centre(labels, idx, (a + b + std::size_t(c)) % 2 == 0);
          if (kept_label(l, opt.keep)) node_label[L.linear(a, b, std::size_t(c))] = l;
        }
  } else {
    // Majority: histogram of voxel labels per lattice cell.
    std::vector<std::array<std::uint32_t, 6>> small;  // fast path for labels 0..4 (+ other)
    std::unordered_map<std::size_t, std::map<std::uint8_t, std::uint32_t>> other;
    small.assign(nn, {0, 0, 0, 0, 0, 0});
    for (std::size_t k = 0; k < g.size[2]; ++k)
      for (std::size_t j = 0; j < g.size[1]; ++j)
        for (std::size_t i = 0; i < g.size[0]; ++i) {
          const double a = (double(i) + 0.5) * g.spacing[0] / S, b = (double(j) + 0.5) * g.spacing[1] / S,
                       c = (double(k) + 0.5) * g.spacing[2] / S;
          const std::size_t ia = std::size_t(a), ib = std::size_t(b), ic = std::size_t(c);
          if (ia >= L.n[0] || ib >= L.n[1] || ic >= L.n[2]) continue;
          const auto l = labels.data[g.linear(i, j, k)];
          const std::size_t node = L.linear(ia, ib, ic);
          if (l < 5) ++small[node][l];
          else ++other[node][l];
        }
    for (std::size_t node = 0; node < nn; ++node) {
      std::uint32_t best = 0;
      std::uint8_t bl = 0;
      for (std::uint8_t l = 0; l < 5; ++l)
        if (small[node][l] > best) {
          best = small[node][l];
          bl = l;
        }
      auto it = other.find(node);
      if (it != other.end())
        for (const auto& [l, cnt] : it->second)
          if (cnt > best) {
            best = cnt;
            bl = l;
          }
      if (kept_label(bl, opt.keep)) node_label[node] = bl;
    }
  }

  if (opt.thin_axes > 0) {
    // Drop whiskers: nodes with no tissue neighbour on either side along thin_axes of the axes.
    auto filled = [&](std::size_t a, std::size_t b, std::size_t c, int ax, long d) {
      long p[3] = {long(a), long(b), long(c)};
      p[ax] += d;
      if (p[ax] < 0 || std::size_t(p[ax]) >= L.n[std::size_t(ax)]) return false;
      return node_label[L.linear(std::size_t(p[0]), std::size_t(p[1]), std::size_t(p[2]))] != 0;
    };
    for (;;) {
      std::vector<std::size_t> thin;
      for (std::size_t c = 0; c < L.n[2]; ++c)
        for (std::size_t b = 0; b < L.n[1]; ++b)
          for (std::size_t a = 0; a < L.n[0]; ++a) {
            if (!node_label[L.linear(a, b, c)]) continue;
            int t = 0;
            for (int ax = 0; ax < 3; ++ax) t += !filled(a, b, c, ax, 1) && !filled(a, b, c, ax, -1);
            if (t >= opt.thin_axes) thin.push_back(L.linear(a, b, c));
          }
      if (thin.empty()) break;
      for (auto q : thin) node_label[q] = 0;
    }
  }

  // Particles in lattice order (z slowest): neighbours in memory are neighbours in space.
  std::vector<std::int64_t> node_particle(nn, -1);
  ParticleSet ps;
  ps.spacing_mm = S;
  ps.lattice_axes = g.direction;
  std::size_t count = 0;
  for (std::size_t q = 0; q < nn; ++q)
    if (node_label[q]) node_particle[q] = std::int64_t(count++);
  ps.resize(count);
  const double vol = S * S * S;
  const long off[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  std::vector<double> open_dir(3 * count, 0.0);  // sum of the missing neighbours' directions (patient frame)
#pragma omp parallel for schedule(static)
  for (long c = 0; c < long(L.n[2]); ++c)
    for (std::size_t b = 0; b < L.n[1]; ++b)
      for (std::size_t a = 0; a < L.n[0]; ++a) {
        const std::size_t q = L.linear(a, b, std::size_t(c));
        const std::int64_t p = node_particle[q];
        if (p < 0) continue;
        const std::size_t i = std::size_t(p);
        const auto pos = L.centre(a, b, std::size_t(c));
        ps.x[i] = pos[0];
        ps.y[i] = pos[1];
        ps.z[i] = pos[2];
        ps.id[i] = std::int64_t(q);  // the lattice node index: stable across runs
        ps.label[i] = node_label[q];
        ps.volume_mm3[i] = vol;
        bool surf = false;
        bool at_border = false;
        double lat[3] = {0, 0, 0};
        for (const auto& o : off) {
          const long na = long(a) + o[0], nb = long(b) + o[1], nc = c + o[2];
          const bool beyond = na < 0 || nb < 0 || nc < 0 || na >= long(L.n[0]) || nb >= long(L.n[1]) || nc >= long(L.n[2]);
          const bool out = beyond || node_particle[L.linear(std::size_t(na), std::size_t(nb), std::size_t(nc))] < 0;
          if (out) {
            surf = true;
            at_border = at_border || beyond;
            for (int d = 0; d < 3; ++d) lat[d] += double(o[d]);
          }
        }
        // Tissue that reaches the edge of the image goes on beyond it: an open boundary (unless
        // the caller says the image border is the tissue's own surface).
        ps.surface[i] = at_border && opt.border_open ? kOpenSurface : std::uint8_t(surf);
        // The directions to the missing neighbours, in the patient frame (open sides, fallback normal).
        double* missing = &open_dir[3 * i];
        for (int d = 0; d < 3; ++d)
          missing[d] = g.direction[std::size_t(d) * 3 + 0] * lat[0] + g.direction[std::size_t(d) * 3 + 1] * lat[1] +
                       g.direction[std::size_t(d) * 3 + 2] * lat[2];
        double nrm[3] = {0, 0, 0};
        if (surf) {
          if (sdf) {
            const double h = 0.5 * S;
            for (int d = 0; d < 3; ++d) {
              Vec3d pp = pos, pm = pos;
              pp[std::size_t(d)] += h;
              pm[std::size_t(d)] -= h;
              nrm[d] = sample_trilinear(*sdf, pp) - sample_trilinear(*sdf, pm);
            }
          }
          double len = std::sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
          if (!(len > 1e-12)) {
            // From the lattice: the directions to the missing neighbours.
            for (int d = 0; d < 3; ++d) nrm[d] = missing[d];
            len = std::sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
          }
          if (len > 1e-12)
            for (double& v : nrm) v /= len;
        }
        ps.nx[i] = float(nrm[0]);
        ps.ny[i] = float(nrm[1]);
        ps.nz[i] = float(nrm[2]);
        ps.depth_mm[i] = sdf ? float(std::max(0.0, -sample_trilinear(*sdf, pos))) : 0.f;
      }
  for (const auto& o : opt.open) {
    double top = -1e300;
    for (std::size_t i = 0; i < count; ++i) top = std::max(top, ps.x[i] * o[0] + ps.y[i] * o[1] + ps.z[i] * o[2]);
    for (std::size_t i = 0; i < count; ++i) {
      if (!ps.surface[i]) continue;
      const double* d = &open_dir[3 * i];
      const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      const bool facing = len > 0 && (d[0] * o[0] + d[1] * o[1] + d[2] * o[2]) >= 0.5 * len;
      const double band = opt.open_depth_mm > 0 ? opt.open_depth_mm : S;
      if (facing && ps.x[i] * o[0] + ps.y[i] * o[1] + ps.z[i] * o[2] >= top - band - 1e-9) ps.surface[i] = kOpenSurface;
    }
  }
  if (!sdf) {
    // Depth from the lattice: breadth-first distance (in lattice steps) to a surface particle.
    std::vector<int> d(count, -1);
    std::vector<std::size_t> frontier;
    for (std::size_t i = 0; i < count; ++i)
      if (ps.surface[i]) {
        d[i] = 0;
        frontier.push_back(i);
      }
    std::vector<std::size_t> node_of(count);
    for (std::size_t q = 0; q < nn; ++q)
      if (node_particle[q] >= 0) node_of[std::size_t(node_particle[q])] = q;
    for (int step = 1; !frontier.empty(); ++step) {
      std::vector<std::size_t> next;
      for (auto i : frontier) {
        const std::size_t q = node_of[i];
        const long a = long(q % L.n[0]), b = long((q / L.n[0]) % L.n[1]), c = long(q / (L.n[0] * L.n[1]));
        for (const auto& o : off) {
          const long na = a + o[0], nb = b + o[1], nc = c + o[2];
          if (na < 0 || nb < 0 || nc < 0 || na >= long(L.n[0]) || nb >= long(L.n[1]) || nc >= long(L.n[2])) continue;
          const auto p = node_particle[L.linear(std::size_t(na), std::size_t(nb), std::size_t(nc))];
          if (p < 0 || d[std::size_t(p)] >= 0) continue;
          d[std::size_t(p)] = step;
          next.push_back(std::size_t(p));
        }
      }
      frontier.swap(next);
    }
    for (std::size_t i = 0; i < count; ++i) ps.depth_mm[i] = float(std::max(0, d[i]) * S);
  }
  return ps;
}

void attach_markers(ParticleSet& ps, const ImageGrid& g, const std::vector<std::pair<std::string, Vec3d>>& markers) {
  const double S = ps.spacing_mm;
  Lattice L{g, S, lattice_size(g, S), {-0.5, -0.5, -0.5}};
  std::unordered_map<std::int64_t, std::uint32_t> by_node;
  for (std::size_t i = 0; i < ps.size(); ++i) by_node[ps.id[i]] = std::uint32_t(i);
  for (const auto& [name, p] : markers) {
    const auto c = L.coord(p);
    long c0[3];
    double f[3];
    for (int a = 0; a < 3; ++a) {
      c0[a] = long(std::floor(c[a]));
      f[a] = c[a] - double(c0[a]);
    }
    Marker m;
    m.name = name;
    m.position_mm = p;
    double wsum = 0;
    for (int dz = 0; dz < 2; ++dz)
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          const long a = c0[0] + dx, b = c0[1] + dy, cc = c0[2] + dz;
          if (a < 0 || b < 0 || cc < 0 || a >= long(L.n[0]) || b >= long(L.n[1]) || cc >= long(L.n[2])) continue;
          auto it = by_node.find(std::int64_t(L.linear(std::size_t(a), std::size_t(b), std::size_t(cc))));
          if (it == by_node.end()) continue;
          const double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
          if (w <= 0) continue;
          m.particles.push_back(it->second);
          m.weights.push_back(w);
          wsum += w;
        }
    if (m.particles.empty() || wsum < 1e-6)
      throw InputError("marker " + name + " at (" + std::to_string(p[0]) + ", " + std::to_string(p[1]) + ", " + std::to_string(p[2]) +
                       ") mm is outside the particle set");
    for (auto& w : m.weights) w /= wsum;
    ps.markers.push_back(std::move(m));
  }
}

LabelVolume particle_mask(const ParticleSet& ps, const ImageGrid& grid, const std::vector<std::uint8_t>& labels) {
  LabelVolume m(grid);
  const double h = 0.5 * ps.spacing_mm;
  const auto& A = ps.lattice_axes;  // columns
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (std::find(labels.begin(), labels.end(), ps.label[i]) == labels.end()) continue;
    const Vec3d c = ps.position(i);
    // Index box of the cube's eight corners.
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (int corner = 0; corner < 8; ++corner) {
      Vec3d p = c;
      for (int a = 0; a < 3; ++a) {
        const double sgn = (corner >> a) & 1 ? h : -h;
        for (int r = 0; r < 3; ++r) p[std::size_t(r)] += sgn * A[std::size_t(r) * 3 + std::size_t(a)];
      }
      const auto idx = grid.to_index(p);
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], idx[a]);
        hi[a] = std::max(hi[a], idx[a]);
      }
    }
    long l[3], u[3];
    for (int a = 0; a < 3; ++a) {
      l[a] = std::max(0L, long(std::ceil(lo[a] - 1e-9)));
      u[a] = std::min(long(grid.size[a]) - 1, long(std::floor(hi[a] + 1e-9)));
    }
    for (long k = l[2]; k <= u[2]; ++k)
      for (long j = l[1]; j <= u[1]; ++j)
        for (long ii = l[0]; ii <= u[0]; ++ii) {
          const auto p = grid.to_physical(double(ii), double(j), double(k));
          bool in = true;
          for (int a = 0; a < 3 && in; ++a) {
            double s = 0;
            for (int r = 0; r < 3; ++r) s += (p[std::size_t(r)] - c[std::size_t(r)]) * A[std::size_t(r) * 3 + std::size_t(a)];
            in = s >= -h - 1e-9 && s < h - 1e-9;
          }
          if (in) m.at(std::size_t(ii), std::size_t(j), std::size_t(k)) = 1;
        }
  }
  return m;
}

std::array<double, 3> sample_vector(const VectorVolume& v, const Vec3d& p_mm) {
  const auto c = trilinear_cell(v.grid, p_mm);
  std::array<double, 3> out{0, 0, 0};
  for (int k = 0; k < 8; ++k)
    for (int a = 0; a < 3; ++a) out[std::size_t(a)] += c.weight[k] * v.data[c.voxel[k]][std::size_t(a)];
  return out;
}

std::vector<Vec3d> parse_open_sides(const std::string& list) {
  std::vector<Vec3d> out;
  std::size_t p0 = 0;
  while (p0 <= list.size()) {
    const auto p1 = std::min(list.find(',', p0), list.size());
    const std::string side = list.substr(p0, p1 - p0);
    // LPS: x to the patient's left, y posterior, z superior.
    if (side == "superior") out.push_back({0, 0, 1});
    else if (side == "inferior") out.push_back({0, 0, -1});
    else if (side == "left") out.push_back({1, 0, 0});
    else if (side == "right") out.push_back({-1, 0, 0});
    else if (side == "posterior") out.push_back({0, 1, 0});
    else if (side == "anterior") out.push_back({0, -1, 0});
    else throw UsageError("--open: '" + side + "' is not a side (known: superior, inferior, left, right, anterior, posterior)");
    p0 = p1 + 1;
  }
  return out;
}

nlohmann::json particle_summary(const ParticleSet& ps, const LabelVolume& labels, double spacing_mm) {
  const auto& g = labels.grid;
  std::vector<std::size_t> count(256, 0), pc(256, 0), sc(256, 0);
  for (auto l : labels.data) ++count[l];
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  std::size_t surf = 0, open = 0;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    ++pc[ps.label[i]];
    sc[ps.label[i]] += ps.surface[i] != 0;
    surf += ps.surface[i] != 0;
    open += ps.surface[i] == kOpenSurface;
    const double p[3] = {ps.x[i], ps.y[i], ps.z[i]};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  }
  const double pv = std::pow(spacing_mm, 3) / 1000.0;
  nlohmann::json per = nlohmann::json::object();
  for (int l = 1; l < 256; ++l) {
    if (!pc[std::size_t(l)]) continue;
    const double mask_ml = double(count[std::size_t(l)]) * g.voxel_volume_mm3() / 1000.0;
    per[label_key(std::uint8_t(l))] = {{"label", l},
                                       {"particles", pc[std::size_t(l)]},
                                       {"surface_particles", sc[std::size_t(l)]},
                                       {"particle_volume_ml", double(pc[std::size_t(l)]) * pv},
                                       {"mask_volume_ml", mask_ml},
                                       {"volume_ratio", double(pc[std::size_t(l)]) * pv / mask_ml}};
  }
  nlohmann::json markers = nlohmann::json::array();
  for (const auto& m : ps.markers) markers.push_back({{"name", m.name}, {"position_mm", m.position_mm}, {"particles", m.particles.size()}});
  return {{"particles", ps.size()},
          {"surface_particles", surf},
          {"open_surface_particles", open},
          {"particle_volume_ml", double(ps.size()) * pv},
          {"bbox_mm", {{lo[0], lo[1], lo[2]}, {hi[0], hi[1], hi[2]}}},
          {"labels", per},
          {"markers", markers}};
}

}  // namespace lungmps
