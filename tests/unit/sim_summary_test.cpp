// What lungmps-simulate reports of a run (pipeline/sim_summary): one label's motion against maps
// whose answers are known.
#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/simulate/sim_summary.hpp"

using namespace lungmps;

namespace {

// A 6 x 6 x 10 lattice (5 mm) mapped by x = c + F (X - c) + t.
std::pair<solver::Model, solver::State> mapped(const double F[9], const double t[3]) {
  const auto ps = lattice_block(6, 6, 10, 5.0);
  solver::Model m;
  solver::State s;
  m.n = ps.size();
  const double c[3] = {0.015, 0.015, 0.025};
  for (std::size_t i = 0; i < m.n; ++i) {
    const double X[3] = {ps.x[i] * 1e-3, ps.y[i] * 1e-3, ps.z[i] * 1e-3};
    m.X.push_back(X[0]);
    m.Y.push_back(X[1]);
    m.Z.push_back(X[2]);
    double x[3];
    for (int a = 0; a < 3; ++a) x[a] = c[a] + t[a] + F[3 * a] * (X[0] - c[0]) + F[3 * a + 1] * (X[1] - c[1]) + F[3 * a + 2] * (X[2] - c[2]);
    s.x.push_back(x[0]);
    s.y.push_back(x[1]);
    s.z.push_back(x[2]);
  }
  return {m, s};
}

}  // namespace

TEST(SimSummary, LabelMotionOfARigidShiftAndOfAStretch) {
  std::vector<std::size_t> all(360);
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
  // A shift of (1, -2, 3) mm: every particle moves sqrt(14) mm, the apex and base 3 mm along SI,
  // the affine map is the identity.
  const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, t[3] = {1e-3, -2e-3, 3e-3};
  const auto [m, s] = mapped(I, t);
  const auto r = label_motion(m, s, all, 1.0);
  EXPECT_NEAR(r.umean, std::sqrt(14.0) * 1e-3, 1e-12);
  EXPECT_NEAR(r.umax, std::sqrt(14.0) * 1e-3, 1e-12);
  EXPECT_NEAR(r.apex, 3e-3, 1e-12);
  EXPECT_NEAR(r.base, 3e-3, 1e-12);
  EXPECT_NEAR(r.J, 1.0, 1e-12);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(r.c1[a] - r.c0[a], t[a], 1e-12);
  // A 10 % stretch along SI about the centre: det F = 1.1; the top tenth (z = 47.5 mm, 22.5 mm above
  // the centre) rises 2.25 mm, the bottom tenth falls as much; with the superior axis flipped, the
  // apex is the low-z end (the same magnitude here, by symmetry).
  const double S[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1.1}, zero[3] = {0, 0, 0};
  const auto [m2, s2] = mapped(S, zero);
  const auto r2 = label_motion(m2, s2, all, 1.0);
  EXPECT_NEAR(r2.J, 1.1, 1e-12);
  EXPECT_NEAR(r2.apex, 2.25e-3, 1e-12);
  EXPECT_NEAR(r2.base, 2.25e-3, 1e-12);
  EXPECT_NEAR(r2.umax, 2.25e-3, 1e-12);
  // A shear keeps the volume.
  const double H[9] = {1, 0, 0.3, 0, 1, 0, 0, 0, 1};
  const auto [m3, s3] = mapped(H, zero);
  EXPECT_NEAR(label_motion(m3, s3, all, -1.0).J, 1.0, 1e-12);
}

TEST(SimSummary, ParticlesByLabelInLabelOrder) {
  auto ps = lattice_block(2, 2, 2, 5.0, 4);
  for (std::size_t i = 0; i < 3; ++i) ps.label[i] = 1;
  ps.label[7] = 2;
  const auto by = particles_by_label(ps);
  ASSERT_EQ(by.size(), 3u);
  EXPECT_EQ(by[0].first, 1);
  EXPECT_EQ(by[0].second, (std::vector<std::size_t>{0, 1, 2}));
  EXPECT_EQ(by[1].first, 2);
  EXPECT_EQ(by[1].second, (std::vector<std::size_t>{7}));
  EXPECT_EQ(by[2].first, 4);
  EXPECT_EQ(by[2].second.size(), 4u);
}

// A target through 10 phases on a linear 4 s profile reaches phase k at 0.4 k s; on the cosine
// ramp ("smoothstep") at T / pi acos(1 - 2 k / M); a phase beyond end_s is NaN.
TEST(SimSummary, PhaseTimesWhereTheProfileReachesEachLeg) {
  solver::Profile lin;
  lin.kind = solver::Profile::Kind::linear;
  lin.ramp_s = 4;
  const auto t = phase_times(lin, 10, 4.4);
  ASSERT_EQ(t.size(), 10u);
  for (std::size_t k = 0; k < 10; ++k) EXPECT_NEAR(t[k], 0.4 * double(k + 1), 1e-8) << k;
  solver::Profile cosr;
  cosr.kind = solver::Profile::Kind::smoothstep;
  cosr.ramp_s = 2;
  const auto c = phase_times(cosr, 4, 3);
  // (to 1e-5 s: the cosine is flat at its end, where 1 - 1e-12 is reached 1.3 us early)
  for (std::size_t k = 0; k < 4; ++k) EXPECT_NEAR(c[k], 2 / M_PI * std::acos(1 - 2 * double(k + 1) / 4), 1e-5) << k;
  const auto short_run = phase_times(lin, 10, 2.0);
  EXPECT_NEAR(short_run[4], 2.0, 1e-8);
  EXPECT_TRUE(std::isnan(short_run[5]));
}
