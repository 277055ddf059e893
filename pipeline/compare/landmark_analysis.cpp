#include "pipeline/compare/landmark_analysis.hpp"

#include <cmath>
#include <string>

#include <Eigen/Dense>

#include "particles/error.hpp"

namespace lungmps {

namespace {

double norm(const Vec3d& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }
Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double dot(const Vec3d& a, const Vec3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Normal and tangential magnitude of v against the unit normal n.
std::array<double, 2> split(const Vec3d& v, const Vec3d& n) {
  const double vn = dot(v, n);
  return {std::abs(vn), std::sqrt(std::max(0.0, dot(v, v) - vn * vn))};
}

double mean_of(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / double(v.size());
}

}  // namespace

Affine fit_affine(const std::vector<Vec3d>& from, const std::vector<Vec3d>& to, const std::string& what) {
  const std::size_t n = from.size();
  if (n != to.size())
    throw InputError(what + ": " + std::to_string(n) + " start points against " + std::to_string(to.size()) + " end points");
  if (n < 4) throw InputError(what + ": an affine fit needs at least 4 points, got " + std::to_string(n));
  // Centred, so that coordinates far from the origin (a scanner's table position) do not spoil the
  // normal equations.
  Eigen::Vector3d pm = Eigen::Vector3d::Zero(), qm = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    pm += Eigen::Vector3d(from[i][0], from[i][1], from[i][2]);
    qm += Eigen::Vector3d(to[i][0], to[i][1], to[i][2]);
  }
  pm /= double(n);
  qm /= double(n);
  Eigen::Matrix3d cpp = Eigen::Matrix3d::Zero(), cqp = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = Eigen::Vector3d(from[i][0], from[i][1], from[i][2]) - pm;
    const Eigen::Vector3d q = Eigen::Vector3d(to[i][0], to[i][1], to[i][2]) - qm;
    cpp += p * p.transpose();
    cqp += q * p.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cpp);
  const auto ev = es.eigenvalues();  // ascending
  if (!(ev[2] > 0) || ev[0] < 1e-10 * ev[2]) throw InputError(what + ": the points lie on a plane or a line; no affine map is determined");
  const Eigen::Matrix3d A = cqp * cpp.inverse();
  const Eigen::Vector3d t = qm - A * pm;
  Affine a{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) a[std::size_t(r)][std::size_t(c)] = A(r, c);
    a[std::size_t(r)][3] = t[r];
  }
  return a;
}

Vec3d apply_affine(const Affine& a, const Vec3d& p) {
  Vec3d q{};
  for (std::size_t r = 0; r < 3; ++r) q[r] = a[r][0] * p[0] + a[r][1] * p[1] + a[r][2] * p[2] + a[r][3];
  return q;
}

double polynomial_fit_residual(const std::vector<Vec3d>& from, const std::vector<Vec3d>& to, int degree, const std::string& what) {
  const std::size_t n = from.size();
  if (n != to.size())
    throw InputError(what + ": " + std::to_string(n) + " start points against " + std::to_string(to.size()) + " end points");
  std::vector<std::array<int, 3>> monos;
  for (int a = 0; a <= degree; ++a)
    for (int b = 0; a + b <= degree; ++b)
      for (int c = 0; a + b + c <= degree; ++c) monos.push_back({a, b, c});
  const std::size_t m = monos.size();
  if (n < 3 * m)
    throw InputError(what + ": a degree-" + std::to_string(degree) + " fit needs at least " + std::to_string(3 * m) + " points, got " +
                     std::to_string(n));
  // Centred and scaled to unit spread, so that the monomials stay of order one.
  Vec3d c{0, 0, 0}, sd{0, 0, 0};
  for (const auto& p : from)
    for (std::size_t a = 0; a < 3; ++a) c[a] += p[a] / double(n);
  for (const auto& p : from)
    for (std::size_t a = 0; a < 3; ++a) sd[a] += (p[a] - c[a]) * (p[a] - c[a]) / double(n);
  for (auto& v : sd) v = v > 0 ? std::sqrt(v) : 1.0;
  const auto rows = static_cast<Eigen::Index>(n), cols = static_cast<Eigen::Index>(m);
  Eigen::MatrixXd X(rows, cols), U(rows, 3);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = (from[i][0] - c[0]) / sd[0], y = (from[i][1] - c[1]) / sd[1], z = (from[i][2] - c[2]) / sd[2];
    for (std::size_t k = 0; k < m; ++k)
      X(Eigen::Index(i), Eigen::Index(k)) = std::pow(x, monos[k][0]) * std::pow(y, monos[k][1]) * std::pow(z, monos[k][2]);
    for (std::size_t a = 0; a < 3; ++a) U(Eigen::Index(i), Eigen::Index(a)) = to[i][a] - from[i][a];
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(X);
  if (qr.rank() < cols) throw InputError(what + ": the points do not determine a degree-" + std::to_string(degree) + " fit");
  const Eigen::MatrixXd R = X * qr.solve(U) - U;
  double s = 0;
  for (Eigen::Index i = 0; i < R.rows(); ++i) s += R.row(i).norm();
  return s / double(n);
}

nlohmann::json analyse_landmarks(const std::vector<LandmarkSample>& s, double surface_band_mm, double depth_bin_mm) {
  nlohmann::json out = nlohmann::json::object();
  const std::size_t n = s.size();
  if (n == 0) return out;
  const double dn = double(n);
  out["n"] = n;

  // Per axis: how the predicted displacement follows the true one.
  nlohmann::json axes = nlohmann::json::object();
  Vec3d offset{0, 0, 0};
  const char* names[3] = {"x", "y", "z"};
  for (std::size_t a = 0; a < 3; ++a) {
    double mt = 0, mp = 0;
    for (const auto& q : s) {
      mt += q.end[a] - q.start[a];
      mp += q.predicted[a] - q.start[a];
    }
    mt /= dn;
    mp /= dn;
    double vt = 0, vp = 0, cv = 0;
    for (const auto& q : s) {
      const double t = q.end[a] - q.start[a] - mt, p = q.predicted[a] - q.start[a] - mp;
      vt += t * t;
      vp += p * p;
      cv += t * p;
    }
    offset[a] = mp - mt;
    nlohmann::json j = {
        {"true_mean_mm", mt}, {"predicted_mean_mm", mp}, {"true_sd_mm", std::sqrt(vt / dn)}, {"predicted_sd_mm", std::sqrt(vp / dn)}};
    j["slope"] = vt > 0 ? nlohmann::json(cv / vt) : nlohmann::json(nullptr);
    j["correlation"] = vt > 0 && vp > 0 ? nlohmann::json(cv / std::sqrt(vt * vp)) : nlohmann::json(nullptr);
    axes[names[a]] = j;
  }
  out["per_axis"] = axes;
  out["mean_error_vector_mm"] = offset;
  std::vector<double> e0;
  for (const auto& q : s) e0.push_back(norm(sub(sub(q.predicted, offset), q.end)));
  out["error_without_mean_offset_mm"] = mean_of(e0);

  // Affine: how much of the true motion no affine map explains, and what is left of the prediction
  // once the best affine correction (fitted to the truth itself) is applied to it.
  if (n >= 4) {
    std::vector<Vec3d> p0, p1, pp;
    for (const auto& q : s) {
      p0.push_back(q.start);
      p1.push_back(q.end);
      pp.push_back(q.predicted);
    }
    try {
      const Affine at = fit_affine(p0, p1, "landmarks");
      const Affine ap = fit_affine(pp, p1, "landmarks");
      std::vector<double> rt, rp;
      for (std::size_t i = 0; i < n; ++i) {
        rt.push_back(norm(sub(apply_affine(at, p0[i]), p1[i])));
        rp.push_back(norm(sub(apply_affine(ap, pp[i]), p1[i])));
      }
      out["affine"] = {{"true_motion_residual_mm", mean_of(rt)}, {"prediction_after_best_affine_correction_mm", mean_of(rp)}};
    } catch (const InputError&) {
      out["affine"] = nullptr;  // coplanar points: no affine map is determined
    }
    nlohmann::json poly = nlohmann::json::object();
    for (int deg = 1; deg <= 3; ++deg) {
      try {
        poly[std::to_string(deg)] = polynomial_fit_residual(p0, p1, deg, "landmarks");
      } catch (const InputError&) {
        break;  // too few points, or points that do not determine the fit
      }
    }
    out["true_motion_polynomial_residual_mm"] = poly;
  }

  // Near the start surface: normal and tangential parts of the true motion and of the error.
  std::vector<double> tn, tt, en, et;
  std::vector<std::vector<double>> bins_e, bins_b;
  bool any = false;
  for (const auto& q : s) {
    if (!q.has_surface) continue;
    any = true;
    const Vec3d u = sub(q.end, q.start), e = sub(q.predicted, q.end);
    const auto b = std::size_t(std::max(0.0, q.depth_mm) / depth_bin_mm);
    if (b >= bins_e.size()) {
      bins_e.resize(b + 1);
      bins_b.resize(b + 1);
    }
    bins_e[b].push_back(norm(e));
    bins_b[b].push_back(norm(u));
    if (q.depth_mm > surface_band_mm || !(norm(q.normal) > 0.5)) continue;
    const auto su = split(u, q.normal), se = split(e, q.normal);
    tn.push_back(su[0]);
    tt.push_back(su[1]);
    en.push_back(se[0]);
    et.push_back(se[1]);
  }
  if (any) {
    out["near_surface"] = {{"within_mm", surface_band_mm},   {"n", tn.size()},
                           {"true_normal_mm", mean_of(tn)},  {"true_tangential_mm", mean_of(tt)},
                           {"error_normal_mm", mean_of(en)}, {"error_tangential_mm", mean_of(et)}};
    nlohmann::json bins = nlohmann::json::array();
    for (std::size_t b = 0; b < bins_e.size(); ++b) {
      if (bins_e[b].empty()) continue;
      bins.push_back({{"depth_from_mm", double(b) * depth_bin_mm},
                      {"depth_to_mm", double(b + 1) * depth_bin_mm},
                      {"n", bins_e[b].size()},
                      {"error_mean_mm", mean_of(bins_e[b])},
                      {"no_motion_mean_mm", mean_of(bins_b[b])}});
    }
    out["by_depth"] = bins;
  }
  return out;
}

}  // namespace lungmps
