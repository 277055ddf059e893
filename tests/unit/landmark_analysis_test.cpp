#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "particles/error.hpp"
#include "pipeline/compare/landmark_analysis.hpp"

using namespace lungmps;

namespace {

// Points scattered in a box far from the origin (as a scanner frame puts a lung: z about 1800 mm).
std::vector<Vec3d> cloud(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-80, 80);
  std::vector<Vec3d> p;
  for (std::size_t i = 0; i < n; ++i) p.push_back({u(rng), 30 + u(rng), 1800 + u(rng)});
  return p;
}

}  // namespace

TEST(LandmarkAnalysis, AffineFitRecoversAKnownMapAndRefusesAPlane) {
  const Affine a = {{{1.02, 0.03, -0.01, 4.0}, {-0.05, 0.94, 0.04, -81.5}, {-0.03, -0.07, 0.96, 82.9}}};
  const auto p = cloud(50, 1);
  std::vector<Vec3d> q;
  for (const auto& x : p) q.push_back(apply_affine(a, x));
  const Affine f = fit_affine(p, q, "points.csv");
  for (std::size_t r = 0; r < 3; ++r)
    for (std::size_t c = 0; c < 4; ++c) EXPECT_NEAR(f[r][c], a[r][c], c == 3 ? 1e-8 : 1e-11) << r << "," << c;

  std::vector<Vec3d> flat = p;
  for (auto& x : flat) x[2] = 1800;  // all on one plane
  try {
    fit_affine(flat, q, "points.csv");
    FAIL() << "a plane of points was fitted";
  } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find("points.csv"), std::string::npos) << e.what(); }
  EXPECT_THROW(fit_affine({p[0], p[1], p[2]}, {q[0], q[1], q[2]}, "points.csv"), InputError);
}

TEST(LandmarkAnalysis, SeparatesAMeanOffsetAndTheNormalAndTangentialParts) {
  // True motion: a rotation by 0.1 rad about z and a shift, plus a field no affine map gives
  // (a bump in x along z); predicted: the true motion with the tangential part at the surface
  // missing, plus a constant offset.
  auto p = cloud(400, 2);
  const double c = std::cos(0.1), s = std::sin(0.1);
  const Vec3d offset{1.5, -0.5, 2.0};
  std::vector<LandmarkSample> v;
  for (std::size_t i = 0; i < p.size(); ++i) {
    LandmarkSample q;
    q.start = p[i];
    const Vec3d x = p[i];
    q.end = {c * x[0] - s * x[1] + 3 + 4 * std::sin(x[2] / 20), s * x[0] + c * x[1] - 1, x[2] + 5 + 0.02 * x[0]};
    q.predicted = q.end;
    // The first half lie at the surface z = const with normal +z: the prediction there lacks the
    // true displacement's x and y parts (what a normal-only pull gives) ...
    if (i < p.size() / 2) {
      q.depth_mm = 1;
      q.normal = {0, 0, 1};
      q.predicted = {x[0], x[1], q.end[2]};
    } else {
      q.depth_mm = 12;
      q.normal = {1, 0, 0};
    }
    q.has_surface = true;
    // ... and every prediction is shifted by the same offset.
    for (std::size_t a = 0; a < 3; ++a) q.predicted[a] += offset[a];
    v.push_back(q);
  }
  const auto j = analyse_landmarks(v, 3.0, 5.0);
  // The mean error vector is the offset plus the mean of the missing tangential part.
  double tx = 0, ty = 0;
  for (std::size_t i = 0; i < v.size() / 2; ++i) {
    tx += v[i].end[0] - v[i].start[0];
    ty += v[i].end[1] - v[i].start[1];
  }
  tx /= double(v.size());
  ty /= double(v.size());
  EXPECT_NEAR(double(j["mean_error_vector_mm"][0]), offset[0] - tx, 1e-9);
  EXPECT_NEAR(double(j["mean_error_vector_mm"][1]), offset[1] - ty, 1e-9);
  EXPECT_NEAR(double(j["mean_error_vector_mm"][2]), offset[2], 1e-9);
  // Near the surface: the true motion's normal part is its z part; its tangential part and the
  // error's tangential part are the in-plane displacement; the error's normal part is the offset's z.
  const auto& ns = j["near_surface"];
  EXPECT_EQ(std::size_t(ns["n"]), v.size() / 2);
  EXPECT_NEAR(double(ns["error_normal_mm"]), offset[2], 1e-9);
  double un = 0, ut = 0, et = 0, uz = 0;
  for (const auto& q : v) uz += (q.end[2] - q.start[2]) / double(v.size());
  for (std::size_t i = 0; i < v.size() / 2; ++i) {
    un += std::abs(v[i].end[2] - v[i].start[2]);
    const double ux = v[i].end[0] - v[i].start[0], uy = v[i].end[1] - v[i].start[1];
    ut += std::hypot(ux, uy);
    et += std::hypot(offset[0] - ux, offset[1] - uy);
  }
  EXPECT_NEAR(double(ns["true_normal_mm"]), un / double(v.size() / 2), 1e-9);
  EXPECT_NEAR(double(ns["true_tangential_mm"]), ut / double(v.size() / 2), 1e-9);
  EXPECT_NEAR(double(ns["error_tangential_mm"]), et / double(v.size() / 2), 1e-9);
  // Depth bins: 0-5 mm holds the surface half, 10-15 mm the rest.
  ASSERT_EQ(j["by_depth"].size(), 2u);
  EXPECT_EQ(std::size_t(j["by_depth"][0]["n"]), v.size() / 2);
  EXPECT_DOUBLE_EQ(double(j["by_depth"][1]["depth_from_mm"]), 10.0);
  // The rotation and shift are affine; the 4 mm bump is not: the best affine fit of the true motion
  // leaves part of it (between a tenth and the bump's mean size, 2/pi * 4 mm).
  const double rt = j["affine"]["true_motion_residual_mm"];
  EXPECT_GT(rt, 0.4);
  EXPECT_LT(rt, 8 / M_PI);
  // Axis z: predicted = true + offset everywhere, so slope and correlation 1, SDs equal.
  EXPECT_NEAR(double(j["per_axis"]["z"]["slope"]), 1.0, 1e-9);
  EXPECT_NEAR(double(j["per_axis"]["z"]["correlation"]), 1.0, 1e-9);
  EXPECT_NEAR(double(j["per_axis"]["z"]["true_mean_mm"]), uz, 1e-9);
  EXPECT_NEAR(double(j["per_axis"]["z"]["predicted_mean_mm"]), uz + offset[2], 1e-9);
  EXPECT_NEAR(double(j["per_axis"]["z"]["true_sd_mm"]), double(j["per_axis"]["z"]["predicted_sd_mm"]), 1e-9);
  // Axis x: the surface half predicts no x motion, so the slope is below 1.
  EXPECT_LT(double(j["per_axis"]["x"]["slope"]), 0.9);
}

TEST(LandmarkAnalysis, AnExactPredictionHasNoErrorAndNoSurfaceWithoutStartLabels) {
  const auto p = cloud(30, 3);
  std::vector<LandmarkSample> v;
  for (const auto& x : p) {
    LandmarkSample q;
    q.start = x;
    q.end = {x[0] + 2, x[1] - 3 + 0.01 * x[0], x[2] + 0.5};
    q.predicted = q.end;
    v.push_back(q);
  }
  const auto j = analyse_landmarks(v, 3.0, 5.0);
  EXPECT_EQ(std::size_t(j["n"]), p.size());
  EXPECT_NEAR(double(j["error_without_mean_offset_mm"]), 0.0, 1e-12);
  EXPECT_NEAR(double(j["affine"]["true_motion_residual_mm"]), 0.0, 1e-9);  // the motion is affine
  EXPECT_NEAR(double(j["affine"]["prediction_after_best_affine_correction_mm"]), 0.0, 1e-9);
  EXPECT_FALSE(j.contains("near_surface"));
  EXPECT_FALSE(j.contains("by_depth"));
  EXPECT_TRUE(analyse_landmarks({}, 3.0, 5.0).empty());
}

TEST(LandmarkAnalysis, PolynomialFitsLeaveNothingOfAFieldOfTheirDegree) {
  // A quadratic field: the degree-2 and degree-3 fits reproduce it, the affine fit does not.
  const auto p = cloud(200, 4);
  std::vector<Vec3d> q;
  for (const auto& x : p) {
    const double a = x[0] / 80, b = (x[1] - 30) / 80, c = (x[2] - 1800) / 80;
    q.push_back({x[0] + 2 + 3 * a * a, x[1] - 4 * a * c + b, x[2] + 5 * c * c - 2 * b});
  }
  const double r1 = polynomial_fit_residual(p, q, 1, "points.csv"), r2 = polynomial_fit_residual(p, q, 2, "points.csv"),
               r3 = polynomial_fit_residual(p, q, 3, "points.csv");
  EXPECT_GT(r1, 0.5);
  EXPECT_LT(r2, 1e-9);
  EXPECT_LT(r3, 1e-9);
  // Degree 1 is the affine fit.
  const Affine f = fit_affine(p, q, "points.csv");
  double ra = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3d g = apply_affine(f, p[i]);
    ra += std::sqrt(std::pow(g[0] - q[i][0], 2) + std::pow(g[1] - q[i][1], 2) + std::pow(g[2] - q[i][2], 2)) / double(p.size());
  }
  EXPECT_NEAR(r1, ra, 1e-9);
  // Too few points for 20 terms.
  EXPECT_THROW(polynomial_fit_residual({p.begin(), p.begin() + 40}, {q.begin(), q.begin() + 40}, 3, "points.csv"), InputError);
  std::vector<LandmarkSample> v;
  for (std::size_t i = 0; i < p.size(); ++i) {
    LandmarkSample s;
    s.start = p[i];
    s.end = q[i];
    s.predicted = p[i];
    v.push_back(s);
  }
  const auto j = analyse_landmarks(v, 3.0, 5.0)["true_motion_polynomial_residual_mm"];
  EXPECT_NEAR(double(j["1"]), r1, 1e-12);
  EXPECT_NEAR(double(j["2"]), r2, 1e-12);
  EXPECT_EQ(j.size(), 3u);
}
