// The alignment's fit (align_fit.hpp): the surfaces, the robust cost, Levenberg-Marquardt.
#include "segmentation/align_fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"

namespace lungmps::seg::align_fit {

Side make_side(const LabelVolume& v, std::uint8_t l, const AlignParams& p) {
  Side s;
  std::array<long, 3> margin;
  for (int a = 0; a < 3; ++a) margin[std::size_t(a)] = long(std::ceil((40.0 + p.closing_mm) / v.grid.spacing[std::size_t(a)]));
  LabelVolume sel = select_label(v, l);
  const Box b = bounding_box(sel, margin);
  s.mask = fill_holes(closing(crop(sel, b), p.closing_mm));
  const auto& g = s.mask.grid;
  s.dist.grid = g;
  s.dist.d = surface_signed_distance_mm(s.mask).data;
  for (int a = 0; a < 3; ++a) {
    s.dist.open[a][0] = b.lo[std::size_t(a)] == 0;
    s.dist.open[a][1] = b.hi[std::size_t(a)] == long(v.grid.size[std::size_t(a)]);
  }
  const M3 D = to_eigen(g.direction);
  s.dist.index_to_phys_grad = D * V3(1 / g.spacing[0], 1 / g.spacing[1], 1 / g.spacing[2]).asDiagonal();
  // Volume and centroid of the label's own voxels (not the closed mask).
  double n = 0;
  V3 c = V3::Zero();
  for (std::size_t k = 0; k < v.grid.size[2]; ++k)
    for (std::size_t j = 0; j < v.grid.size[1]; ++j)
      for (std::size_t i = 0; i < v.grid.size[0]; ++i)
        if (v.at(i, j, k) == l) {
          c += to_eigen(v.grid.to_physical(double(i), double(j), double(k)));
          n += 1;
        }
  s.ml = n * v.grid.voxel_volume_mm3() / 1000;
  s.centroid = n > 0 ? V3(c / n) : V3::Zero();
  // The surface shells: voxels with a face neighbour on the other side of the mask.
  const long nx = long(g.size[0]), ny = long(g.size[1]), nz = long(g.size[2]);
  std::vector<std::size_t> shell;
  for (long k = 0; k < nz; ++k)
    for (long j = 0; j < ny; ++j)
      for (long i = 0; i < nx; ++i) {
        const auto here = s.mask.at(std::size_t(i), std::size_t(j), std::size_t(k));
        const long nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
        bool edge = false;
        for (const auto& q : nb)
          if (g.inside(q[0], q[1], q[2]) && s.mask.at(std::size_t(q[0]), std::size_t(q[1]), std::size_t(q[2])) != here) edge = true;
        if (edge) shell.push_back(g.linear(std::size_t(i), std::size_t(j), std::size_t(k)));
      }
  const std::size_t stride = std::max<std::size_t>(1, (shell.size() + std::size_t(p.max_points) - 1) / std::size_t(p.max_points));
  for (std::size_t q = 0; q < shell.size(); q += stride) {
    const std::size_t lin = shell[q];
    const std::size_t i = lin % g.size[0], j = (lin / g.size[0]) % g.size[1], k = lin / (g.size[0] * g.size[1]);
    s.pts.p.push_back(to_eigen(g.to_physical(double(i), double(j), double(k))));
    s.pts.d.push_back(s.dist.d[lin]);
  }
  return s;
}

// The current map as (A, t) about the start centroid c: y = A (x - c) + c + t.
static double cost(const Problem& pb, const Map& m, const std::vector<std::size_t>& fw, const std::vector<std::size_t>& bw) {
  const double s = pb.p.robust_mm, out = cauchy_rho(3 * s, s);
  const M3 Ainv = m.A.inverse();
  double e = 0;
  for (auto q : fw) {
    double r;
    e += pb.forward(m, q, r, nullptr) ? cauchy_rho(r, s) : out;
  }
  for (auto q : bw) {
    double r;
    e += pb.backward(m, Ainv, q, r, nullptr) ? cauchy_rho(r, s) : out;
  }
  return e;
}

double total_cost(const Problem& pb, const Map& m) {
  std::vector<std::size_t> fw(pb.start.pts.p.size()), bw(pb.end.pts.p.size());
  for (std::size_t q = 0; q < fw.size(); ++q) fw[q] = q;
  for (std::size_t q = 0; q < bw.size(); ++q) bw[q] = q;
  return cost(pb, m, fw, bw);
}

Fit fit(const Problem& pb, Map m) {
  const int np = pb.nparams();
  const double s = pb.p.robust_mm;
  double lambda = -1;
  long it = 0;
  for (; it < pb.p.iterations; ++it) {
    // The points that take part at the current map, their weights, the normal equations.
    std::vector<std::size_t> fw, bw;
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(np, np);
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(np);
    const M3 Ainv = m.A.inverse();
    std::vector<double> J(static_cast<std::size_t>(np), 0.0);
    auto add = [&](double r) {
      const double w = cauchy_w(r, s);
      const Eigen::Map<const Eigen::VectorXd> j(J.data(), np);
      H.noalias() += w * j * j.transpose();
      grad.noalias() += w * r * j;
    };
    for (std::size_t q = 0; q < pb.start.pts.p.size(); ++q) {
      double r;
      if (pb.forward(m, q, r, J.data())) fw.push_back(q), add(r);
    }
    for (std::size_t q = 0; q < pb.end.pts.p.size(); ++q) {
      double r;
      if (pb.backward(m, Ainv, q, r, J.data())) bw.push_back(q), add(r);
    }
    if (fw.size() + bw.size() < std::size_t(4 * np)) break;
    const double e0 = cost(pb, m, fw, bw);
    if (lambda < 0) lambda = 1e-3;  // Marquardt: relative to each diagonal entry
    bool accepted = false;
    Map trial;
    for (int tries = 0; tries < 12 && !accepted; ++tries) {
      Eigen::MatrixXd Hd = H;
      for (int a = 0; a < np; ++a) Hd(a, a) += lambda * std::max(H(a, a), 1e-12);
      const Eigen::VectorXd delta = -Hd.ldlt().solve(grad);
      trial = m;
      if (pb.model == Model::translation) {
        trial.t = m.t + V3(delta[0], delta[1], delta[2]);
      } else if (pb.model == Model::rigid) {
        trial.A = rotation_of(V3(delta[0], delta[1], delta[2])) * m.A;
        trial.t = m.t + V3(delta[3], delta[4], delta[5]);
      } else {
        for (int rr = 0; rr < 3; ++rr)
          for (int cc = 0; cc < 3; ++cc) trial.A(rr, cc) += delta[3 * rr + cc];
        trial.t += V3(delta[9], delta[10], delta[11]);
      }
      if (!(trial.A.determinant() > 0.05)) {
        lambda *= 4;
        continue;
      }
      const double e1 = cost(pb, trial, fw, bw);
      if (e1 < e0) {
        accepted = true;
        lambda = std::max(lambda / 3, 1e-12);
        const double change = (trial.A - m.A).cwiseAbs().maxCoeff() * 100 + (trial.t - m.t).cwiseAbs().maxCoeff();
        m = trial;
        if (change < 1e-4 || (e0 - e1) < 1e-9 * e0) return {m, it + 1};
      } else {
        lambda *= 4;
      }
    }
    if (!accepted) break;
  }
  return {m, it};
}

// Surface mismatch of a map over both sides (every point used; rms over those within 3 sigma).
void mismatch(const Problem& pb, const Map& m, AlignStage& st) {
  const M3 Ainv = m.A.inverse();
  double sum2 = 0, sum_abs = 0;
  std::size_t n = 0, inl = 0;
  auto take = [&](double r) {
    sum_abs += std::fabs(r);
    ++n;
    if (std::fabs(r) <= 3 * pb.p.robust_mm) sum2 += r * r, ++inl;
  };
  for (std::size_t q = 0; q < pb.start.pts.p.size(); ++q) {
    double r;
    if (pb.forward(m, q, r, nullptr)) take(r);
  }
  for (std::size_t q = 0; q < pb.end.pts.p.size(); ++q) {
    double r;
    if (pb.backward(m, Ainv, q, r, nullptr)) take(r);
  }
  st.rms_mm = inl ? std::sqrt(sum2 / double(inl)) : 0;
  st.mean_abs_mm = n ? sum_abs / double(n) : 0;
  st.inlier_fraction = n ? double(inl) / double(n) : 0;
}

// Dice of the start mask mapped by m against the end mask (every second voxel of the end box
// along each axis; the mapped start volume is det A times the start's).
double mapped_dice(const Side& start, const Side& end, const Map& m) {
  const M3 Ainv = m.A.inverse();
  const auto& g = end.mask.grid;
  double both = 0, in_end = 0, start_n = 0;
  for (auto v : start.mask.data) start_n += v != 0;
  const double start_mm3 = start_n * start.mask.grid.voxel_volume_mm3() * m.A.determinant();
  for (std::size_t k = 0; k < g.size[2]; k += 2)
    for (std::size_t j = 0; j < g.size[1]; j += 2)
      for (std::size_t i = 0; i < g.size[0]; i += 2) {
        if (!end.mask.at(i, j, k)) continue;
        in_end += 1;
        const V3 z = Ainv * (to_eigen(g.to_physical(double(i), double(j), double(k))) - m.c - m.t) + m.c;
        std::size_t lin;
        if (start.mask.grid.nearest_voxel({z[0], z[1], z[2]}, &lin) && start.mask.data[lin]) both += 1;
      }
  const double cell = 8 * g.voxel_volume_mm3();
  const double end_mm3 =
      double(std::count_if(end.mask.data.begin(), end.mask.data.end(), [](std::uint8_t v) { return v != 0; })) * g.voxel_volume_mm3();
  (void)in_end;
  return 2 * both * cell / std::max(start_mm3 + end_mm3, 1e-9);
}

AffineMap to_affine(const Map& m) {
  AffineMap a;
  a.A = from_eigen(m.A);
  a.t = from_eigen(m.t);
  a.centre = from_eigen(m.c);
  return a;
}

}  // namespace lungmps::seg::align_fit
