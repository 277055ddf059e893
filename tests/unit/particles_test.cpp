#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <memory>
#include <set>

#include "particles/error.hpp"
#include "particles/neighbours.hpp"
#include "particles/voxelize.hpp"

using namespace lungmps;

namespace {
struct Pts {
  std::vector<double> x, y, z;
};
Pts lattice(int n, double h) {
  Pts p;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        p.x.push_back(i * h);
        p.y.push_back(j * h);
        p.z.push_back(k * h);
      }
  return p;
}
// Exact number of lattice points (other than the origin) within r lattice units.
std::size_t exact_count(double r) {
  std::size_t c = 0;
  const int R = int(std::ceil(r));
  for (int k = -R; k <= R; ++k)
    for (int j = -R; j <= R; ++j)
      for (int i = -R; i <= R; ++i)
        if ((i || j || k) && i * i + j * j + k * k <= r * r + 1e-9) ++c;
  return c;
}
}  // namespace

TEST(Neighbours, InteriorCountsEqualExactLatticeCounts) {
  const double h = 0.005;
  const int n = 12;
  const auto p = lattice(n, h);
  for (double r : {1.0, 1.5, 2.1, 3.1}) {
    const auto nl = build_neighbours(p.x.data(), p.y.data(), p.z.data(), p.x.size(), r * h);
    const int c = n / 2;
    const std::size_t centre = std::size_t(c + n * (c + n * c));
    EXPECT_EQ(nl.count(centre), exact_count(r)) << "radius " << r;
  }
  EXPECT_EQ(exact_count(2.1), 32u);  // docs/solver.md 2
  EXPECT_EQ(exact_count(3.1), 122u);
}

TEST(Neighbours, SymmetricSortedNoDuplicatesAndEdgesFound) {
  const double h = 1.0;
  const auto p = lattice(7, h);
  const auto nl = build_neighbours(p.x.data(), p.y.data(), p.z.data(), p.x.size(), 2.1 * h);
  for (std::size_t i = 0; i < nl.size(); ++i) {
    std::set<std::uint32_t> seen;
    for (auto q = nl.start[i]; q < nl.start[i + 1]; ++q) {
      const auto j = nl.index[q];
      EXPECT_NE(j, i);
      EXPECT_TRUE(seen.insert(j).second) << "duplicate";
      if (q > nl.start[i]) { EXPECT_LT(nl.index[q - 1], j); }
      // symmetric: i is in j's list
      bool found = false;
      for (auto r = nl.start[j]; r < nl.start[j + 1]; ++r) found |= nl.index[r] == i;
      EXPECT_TRUE(found);
    }
  }
  // A corner particle: the lattice points of the positive octant within 2.1.
  std::size_t corner = 0;
  for (int k = 0; k <= 2; ++k)
    for (int j = 0; j <= 2; ++j)
      for (int i = 0; i <= 2; ++i)
        if ((i || j || k) && i * i + j * j + k * k <= 2.1 * 2.1) ++corner;
  EXPECT_EQ(nl.count(0), corner);
}

TEST(Neighbours, UpperRowsAreTheFullRowsAboveTheDiagonalAndTransposeBack) {
  // An irregular set (a jittered lattice with holes), so that rows differ in length.
  auto p = lattice(8, 1.0);
  std::vector<double> x, y, z;
  std::uint64_t seed = 12345;
  for (std::size_t i = 0; i < p.x.size(); ++i) {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    if ((seed >> 60) == 0) continue;  // about 1 in 16 dropped
    const double jit = double((seed >> 20) % 1000) / 1000.0 - 0.5;
    x.push_back(p.x[i] + 0.2 * jit);
    y.push_back(p.y[i] - 0.1 * jit);
    z.push_back(p.z[i] + 0.15 * jit);
  }
  const auto full = build_neighbours(x.data(), y.data(), z.data(), x.size(), 2.1);
  const auto up = build_neighbours(x.data(), y.data(), z.data(), x.size(), 2.1, Rows::upper);
  ASSERT_EQ(up.rows, Rows::upper);
  ASSERT_EQ(2 * up.entries(), full.entries());
  EXPECT_EQ(up.pairs(), full.pairs());
  for (std::size_t i = 0; i < x.size(); ++i) {
    std::vector<std::uint32_t> above;
    for (auto q = full.start[i]; q < full.start[i + 1]; ++q)
      if (full.index[q] > i) above.push_back(full.index[q]);
    const std::vector<std::uint32_t> got(up.index.begin() + long(up.start[i]), up.index.begin() + long(up.start[i + 1]));
    ASSERT_EQ(got, above) << "row " << i;
  }
  const auto back = full_rows(up);
  EXPECT_EQ(back.start, full.start);
  EXPECT_EQ(back.index, full.index);
  EXPECT_THROW(full_rows(full), UsageError);
}

TEST(Neighbours, PointsOnCellBordersAreFound) {
  // Radius equal to the spacing: neighbours lie exactly on the cell borders.
  std::vector<double> x = {0, 1, 2, 0, 0}, y = {0, 0, 0, 1, 0}, z = {0, 0, 0, 0, 1};
  const auto nl = build_neighbours(x.data(), y.data(), z.data(), x.size(), 1.0);
  EXPECT_EQ(nl.count(0), 3u);
  EXPECT_EQ(nl.count(1), 2u);
  EXPECT_EQ(nl.count(2), 1u);
}

namespace {
LabelVolume sphere_labels(double r_mm, double vox, std::uint8_t lab) {
  ImageGrid g;
  const std::size_t n = std::size_t(std::ceil(2 * r_mm / vox)) + 6;
  g.size = {n, n, n};
  g.spacing = {vox, vox, vox};
  const double c = 0.5 * double(n - 1) * vox;
  g.origin = {-c, -c, -c};
  LabelVolume v(g);
  for (std::size_t k = 0; k < n; ++k)
    for (std::size_t j = 0; j < n; ++j)
      for (std::size_t i = 0; i < n; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= r_mm * r_mm) v.at(i, j, k) = lab;
      }
  return v;
}

// A 1 mm grid of the given size with label 1 on the voxel box [lo, hi) (indices).
LabelVolume box_labels(std::array<std::size_t, 3> size, std::array<std::size_t, 3> lo, std::array<std::size_t, 3> hi) {
  ImageGrid g;
  g.size = size;
  g.spacing = {1, 1, 1};
  LabelVolume v(g);
  for (std::size_t k = lo[2]; k < hi[2]; ++k)
    for (std::size_t j = lo[1]; j < hi[1]; ++j)
      for (std::size_t i = lo[0]; i < hi[0]; ++i) v.at(i, j, k) = 1;
  return v;
}
}  // namespace

TEST(Voxelize, SphereVolumeSurfaceAndNormals) {
  const auto lab = sphere_labels(40, 1.0, 1);
  VoxelizeOptions opt;
  opt.spacing_mm = 4;
  const auto ps = voxelize(lab, opt, nullptr);
  const double vol = double(ps.size()) * 64.0;
  const double exact = 4.0 / 3.0 * M_PI * 40 * 40 * 40;
  EXPECT_NEAR(vol / exact, 1.0, 0.03);
  std::size_t surf = 0;
  double worst_dot = 1;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (!ps.surface[i]) {
      EXPECT_EQ(ps.nx[i], 0.f);
      continue;
    }
    ++surf;
    const double r = std::sqrt(ps.x[i] * ps.x[i] + ps.y[i] * ps.y[i] + ps.z[i] * ps.z[i]);
    EXPECT_GT(r, 40 - 2 * 4.0);
    const double dot = (ps.x[i] * ps.nx[i] + ps.y[i] * ps.ny[i] + ps.z[i] * ps.nz[i]) / r;
    worst_dot = std::min(worst_dot, dot);
  }
  EXPECT_GT(surf, 0u);
  EXPECT_GT(worst_dot, 0.3);  // lattice normals point outwards
}

TEST(Voxelize, CentreAndMajorityRulesDiffer) {
  // A 3x3x3-voxel cell per particle (spacing 3 mm over 1 mm voxels): label 1 fills 3 of the 27
  // voxels, including the one at the cell centre (voxel 1,1,1).
  ImageGrid g;
  g.size = {3, 3, 3};
  g.spacing = {1, 1, 1};
  LabelVolume v(g);
  v.at(1, 1, 1) = 1;
  v.at(0, 1, 1) = 1;
  v.at(1, 0, 1) = 1;
  VoxelizeOptions opt;
  opt.spacing_mm = 3;
  opt.rule = LabelRule::centre;
  EXPECT_EQ(voxelize(v, opt, nullptr).size(), 1u);
  opt.rule = LabelRule::majority;
  EXPECT_EQ(voxelize(v, opt, nullptr).size(), 0u);  // background holds 24 of 27 voxels
  for (std::size_t k = 0; k < 3; ++k)
    for (std::size_t j = 0; j < 3; ++j)
      for (std::size_t i = 0; i < 3; ++i)
        if (k == 0 || (k == 1 && j == 2)) v.at(i, j, k) = 2;  // 12 voxels of label 2
  v.at(2, 1, 1) = 2;
  const auto ps = voxelize(v, opt, nullptr);
  ASSERT_EQ(ps.size(), 1u);
  EXPECT_EQ(ps.label[0], 2);  // 13 voxels of 2 against 3 of 1 and 11 of background
}

TEST(Voxelize, CentreRuleOnVoxelFacesKeepsPositionAndVolume) {
  // A lattice of twice the voxel pitch from the image corner puts every node on a face between
  // voxels. A block whose faces fall on node positions must come out where it is and as large as it
  // is: rounding half away from zero moved it by half a voxel (1.25 mm), tissue on every tie made
  // it one node layer larger.
  ImageGrid g;
  g.size = {48, 48, 20};
  g.spacing = {2.5, 2.5, 3.0};
  g.origin = {-60, -60, -30};
  LabelVolume v(g);
  double cx = 0, cy = 0, n = 0;
  for (std::size_t k = 3; k < 13; ++k)  // 30 mm: six lattice layers
    for (std::size_t j = 9; j <= 30; ++j)
      for (std::size_t i = 9; i <= 30; ++i) {
        v.at(i, j, k) = 1;
        const auto p = g.to_physical(double(i), double(j), double(k));
        cx += p[0];
        cy += p[1];
        ++n;
      }
  VoxelizeOptions opt;
  opt.spacing_mm = 5;
  const auto ps = voxelize(v, opt, nullptr);
  double px = 0, py = 0;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    px += ps.x[i];
    py += ps.y[i];
  }
  px /= double(ps.size());
  py /= double(ps.size());
  std::printf("block centre (%.3f, %.3f) mm, particles (%.3f, %.3f) mm, volume ratio %.4f\n", cx / n, cy / n, px, py,
              double(ps.size()) * 125 / (n * g.voxel_volume_mm3()));
  EXPECT_NEAR(px, cx / n, 0.1);
  EXPECT_NEAR(py, cy / n, 0.1);
  EXPECT_NEAR(double(ps.size()) * 125 / (n * g.voxel_volume_mm3()), 1.0, 0.03);
}

TEST(Voxelize, OpenSidesAndTheImageEdge) {
  // A slab that fills the image in x (cut by the image edges there) and stops inside it in y and z.
  const auto v = box_labels({20, 20, 20}, {0, 4, 4}, {20, 16, 16});
  VoxelizeOptions opt;
  opt.spacing_mm = 2;
  auto count = [](const ParticleSet& ps, std::uint8_t s) {
    std::size_t c = 0;
    for (auto x : ps.surface) c += x == s;
    return c;
  };
  const auto a = voxelize(v, opt, nullptr);
  // The two x ends (6 x 6 particles each) are open; the four other faces are surface.
  EXPECT_EQ(count(a, kOpenSurface), 72u);
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a.surface[i] == kOpenSurface) { EXPECT_TRUE(a.x[i] < 2 || a.x[i] > 17) << a.x[i]; }
  }
  // Superior (+z) named open too: its top layer joins them (8 x 6 more between the x ends).
  opt.open = {{0, 0, 1}};
  const auto b = voxelize(v, opt, nullptr);
  EXPECT_EQ(count(b, kOpenSurface), 72u + 48u);
  for (std::size_t i = 0; i < b.size(); ++i) {
    if (b.surface[i] == kOpenSurface && b.x[i] > 2 && b.x[i] < 17) { EXPECT_GT(b.z[i], 13.0); }
  }
}

TEST(Voxelize, DropThinRemovesSheetsLinesAndLonePointsOnly) {
  // A 6 x 6 x 6 block of tissue with a fin on its top (one voxel thick in x, 6 x 3 in y, z), a line
  // of 3 voxels along x out of its +x face, and a lone voxel apart; lattice = voxels (1 mm). A layer
  // on a face is the block's own surface (tissue on one side): only tissue with none on either side
  // along an axis is thin along it.
  auto v = box_labels({20, 12, 12}, {2, 2, 2}, {8, 8, 8});
  for (std::size_t k = 8; k < 11; ++k)
    for (std::size_t j = 2; j < 8; ++j) v.at(4, j, k) = 1;  // the fin: one site thick in x
  for (std::size_t i = 8; i < 11; ++i) v.at(i, 4, 4) = 1;   // the line
  v.at(16, 9, 9) = 1;                                       // the lone point
  VoxelizeOptions opt;
  opt.spacing_mm = 1;
  EXPECT_EQ(voxelize(v, opt, nullptr).size(), 216u + 18u + 3u + 1u);
  opt.thin_axes = 2;  // lines (thin in y and z) and lone points; the fin is thin in x only
  EXPECT_EQ(voxelize(v, opt, nullptr).size(), 216u + 18u);
  opt.thin_axes = 1;  // the fin too; the block, thick along every axis, stays whole
  const auto ps = voxelize(v, opt, nullptr);
  ASSERT_EQ(ps.size(), 216u);
  for (std::size_t i = 0; i < ps.size(); ++i) {
    EXPECT_GT(ps.x[i], 1.9);
    EXPECT_LT(ps.x[i], 8.1);
    EXPECT_LT(ps.z[i], 8.1);
  }
}

TEST(Voxelize, AirwaysLeftOutByDefaultAndKeepList) {
  auto lab = sphere_labels(10, 1.0, 1);
  for (std::size_t i = 0; i < lab.data.size() / 2; ++i)
    if (lab.data[i]) lab.data[i] = 3;
  VoxelizeOptions opt;
  opt.spacing_mm = 2;
  const auto a = voxelize(lab, opt, nullptr);
  for (auto l : a.label) EXPECT_EQ(l, 1);
  opt.keep = {3};
  const auto b = voxelize(lab, opt, nullptr);
  ASSERT_GT(b.size(), 0u);
  for (auto l : b.label) EXPECT_EQ(l, 3);
}

TEST(Voxelize, MarkersInterpolateAndOutsideFails) {
  const auto lab = sphere_labels(20, 1.0, 1);
  VoxelizeOptions opt;
  opt.spacing_mm = 2;
  auto ps = voxelize(lab, opt, nullptr);
  attach_markers(ps, lab.grid, {{"m1", {1.3, -2.7, 4.1}}});
  ASSERT_EQ(ps.markers.size(), 1u);
  const auto& m = ps.markers[0];
  EXPECT_EQ(m.particles.size(), 8u);
  Vec3d p{0, 0, 0};
  double ws = 0;
  for (std::size_t k = 0; k < m.particles.size(); ++k) {
    p[0] += m.weights[k] * ps.x[m.particles[k]];
    p[1] += m.weights[k] * ps.y[m.particles[k]];
    p[2] += m.weights[k] * ps.z[m.particles[k]];
    ws += m.weights[k];
  }
  EXPECT_NEAR(ws, 1.0, 1e-12);
  EXPECT_NEAR(p[0], 1.3, 1e-9);
  EXPECT_NEAR(p[1], -2.7, 1e-9);
  EXPECT_NEAR(p[2], 4.1, 1e-9);
  EXPECT_THROW(attach_markers(ps, lab.grid, {{"far", {100, 0, 0}}}), InputError);
}

#include "particles/interpolate.hpp"

TEST(DisplacementField, ReproducesAnAffineFieldAndRefusesFarPoints) {
  ImageGrid g;
  g.size = {20, 20, 20};
  g.spacing = {1, 1, 1};
  LabelVolume v(g, 1);
  VoxelizeOptions opt;
  opt.spacing_mm = 2;
  const auto ps = voxelize(v, opt, nullptr);
  std::vector<double> u(3 * ps.size());
  auto affine = [](double x, double y, double z, int c) {
    const double A[3][3] = {{0.01, 0.002, 0}, {0, -0.02, 0.005}, {0.003, 0, 0.04}};
    const double b[3] = {1, -2, 0.5};
    return b[c] + A[c][0] * x + A[c][1] * y + A[c][2] * z;
  };
  for (std::size_t i = 0; i < ps.size(); ++i)
    for (int c = 0; c < 3; ++c) u[3 * i + std::size_t(c)] = affine(ps.x[i], ps.y[i], ps.z[i], c);
  DisplacementField f(ps, u);
  for (const Vec3d p : {Vec3d{3.3, 7.1, 9.9}, Vec3d{0.2, 0.2, 0.2}, Vec3d{18.9, 10, 1}}) {
    Vec3d d;
    ASSERT_TRUE(f.at(p, &d));
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(d[std::size_t(c)], affine(p[0], p[1], p[2], c), 1e-9);
  }
  Vec3d d;
  EXPECT_FALSE(f.at({100, 100, 100}, &d));
}

// The field keeps its own copy of the particles (the set it was built from may be gone), a sparse
// set (two particles 3.5 km apart) gets coarser cells instead of a grid of 8 10^15 cells, and a
// displacement array of the wrong length is refused naming both counts.
TEST(DisplacementField, OwnsItsDataAndCopesWithASparseSet) {
  std::unique_ptr<DisplacementField> f;
  {
    ParticleSet ps;
    ps.spacing_mm = 5;
    for (const double x : {0.0, 2.0e6}) {
      ps.x.push_back(x);
      ps.y.push_back(x);
      ps.z.push_back(x);
    }
    f = std::make_unique<DisplacementField>(ps, std::vector<double>{1, 2, 3, -4, -5, -6});
    EXPECT_THROW(DisplacementField(ps, std::vector<double>{1, 2, 3}), InputError);
  }
  Vec3d d;
  ASSERT_TRUE(f->at({1, 0, 0}, &d));  // one particle in reach: its displacement
  EXPECT_DOUBLE_EQ(d[0], 1);
  EXPECT_DOUBLE_EQ(d[2], 3);
  ASSERT_TRUE(f->at({2.0e6 - 2, 2.0e6 + 1, 2.0e6}, &d));
  EXPECT_DOUBLE_EQ(d[1], -5);
  EXPECT_FALSE(f->at({1.0e6, 1.0e6, 1.0e6}, &d));
}

// A subset carries every per-particle array (hu too) in the order asked, keeps the lattice and the
// frame, and drops the markers (their indices would be wrong).
TEST(ParticleSet, SubsetCarriesEveryArrayInOrder) {
  ParticleSet ps = lattice_block(3, 2, 2, 5.0, 4);
  ps.superior_z = -1;
  ps.hu.assign(ps.size(), 0.f);
  for (std::size_t i = 0; i < ps.size(); ++i) {
    ps.id[i] = std::int64_t(100 + i), ps.volume_mm3[i] = double(i), ps.nx[i] = float(i), ps.ny[i] = float(2 * i), ps.nz[i] = float(3 * i);
    ps.depth_mm[i] = float(i) / 2, ps.hu[i] = -float(i), ps.label[i] = std::uint8_t(i % 3);
  }
  ps.markers.push_back({"m", {0, 0, 0}, {0, 1}, {0.5, 0.5}});
  const std::vector<std::size_t> keep{7, 2, 11};
  const ParticleSet s = ps.subset(keep);
  ASSERT_EQ(s.size(), 3u);
  s.validate("subset");
  auto same = [&keep](const auto& got, const auto& was, const char* name) {
    for (std::size_t k = 0; k < keep.size(); ++k) EXPECT_EQ(got[k], was[keep[k]]) << name << " of kept particle " << k;
  };
  same(s.x, ps.x, "x"), same(s.y, ps.y, "y"), same(s.z, ps.z, "z"), same(s.id, ps.id, "id"), same(s.label, ps.label, "label");
  same(s.volume_mm3, ps.volume_mm3, "volume"), same(s.surface, ps.surface, "surface"), same(s.nx, ps.nx, "nx"), same(s.ny, ps.ny, "ny");
  same(s.nz, ps.nz, "nz"), same(s.depth_mm, ps.depth_mm, "depth"), same(s.hu, ps.hu, "hu");
  EXPECT_EQ(s.spacing_mm, 5.0);
  EXPECT_EQ(s.superior_z, -1);
  EXPECT_TRUE(s.markers.empty());
}
