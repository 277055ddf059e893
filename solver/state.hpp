#pragma once
// The evolving state (SI) and the force accumulators, structure of arrays.
#include <algorithm>
#include <array>
#include <vector>

namespace lungmps::solver {

struct State {
  std::vector<double> x, y, z;     // current positions (m)
  std::vector<double> vx, vy, vz;  // velocities (m/s)
  // Orientation (unit quaternion w,x,y,z) and angular velocity (rad/s); empty unless the
  // formulation carries particle rotations (mps_song).
  std::vector<double> qw, qx, qy, qz, wx, wy, wz;
  double t = 0;
  long step = 0;
  bool has_rotation() const { return !qw.empty(); }
};

struct Forces {
  std::vector<double> fx, fy, fz;  // N
  std::vector<double> tx, ty, tz;  // N m (rotational formulations)
  void resize(std::size_t n, bool rot) {
    fx.assign(n, 0);
    fy.assign(n, 0);
    fz.assign(n, 0);
    if (rot) {
      tx.assign(n, 0);
      ty.assign(n, 0);
      tz.assign(n, 0);
    }
  }
  void zero() {
    std::fill(fx.begin(), fx.end(), 0.0);
    std::fill(fy.begin(), fy.end(), 0.0);
    std::fill(fz.begin(), fz.end(), 0.0);
    std::fill(tx.begin(), tx.end(), 0.0);
    std::fill(ty.begin(), ty.end(), 0.0);
    std::fill(tz.begin(), tz.end(), 0.0);
  }
};

// The loop over particles the force, kick, drift and watch kernels run in (OpenMP policy lives here);
// a part's own loop over its few particles (a nodal load, a constraint) and the order-fixed
// reductions (sums_over_particles below) keep their bits by running in index order.
template <typename Kernel>
inline void for_each_particle(std::size_t n, Kernel&& k) {
#pragma omp parallel for schedule(static)
  for (long i = 0; i < long(n); ++i) k(std::size_t(i));
}

// Sums over particles are taken over fixed blocks of kSumBlock particles, each in index order,
// and the block sums added in block order: the same bits at any team size, so that the thread
// count (which ThreadTuner may change between steps) never changes a result.
constexpr std::size_t kSumBlock = 2048;

// N sums at once: k(i, acc) adds particle i's terms to acc (std::array<double, N>).
template <std::size_t N, typename Kernel>
inline std::array<double, N> sums_over_particles(std::size_t n, Kernel&& k) {
  const long nb = long((n + kSumBlock - 1) / kSumBlock);
  std::vector<std::array<double, N>> part(std::size_t(nb), std::array<double, N>{});
#pragma omp parallel for schedule(static)
  for (long b = 0; b < nb; ++b) {
    std::array<double, N> acc{};
    const std::size_t end = std::min(n, std::size_t(b + 1) * kSumBlock);
    for (std::size_t i = std::size_t(b) * kSumBlock; i < end; ++i) k(i, acc);
    part[std::size_t(b)] = acc;
  }
  std::array<double, N> s{};
  for (const auto& a : part)
    for (std::size_t c = 0; c < N; ++c) s[c] += a[c];
  return s;
}

// The same with one double (energies, norms).
template <typename Kernel>
inline double sum_over_particles(std::size_t n, Kernel&& k) {
  return sums_over_particles<1>(n, [&](std::size_t i, std::array<double, 1>& acc) { acc[0] += k(i); })[0];
}

}  // namespace lungmps::solver
