#pragma once
// The evolving state (SI) and the force accumulators, structure of arrays.
#include <algorithm>
#include <vector>

namespace lungmps::solver {

struct State {
  std::vector<double> x, y, z;      // current positions (m)
  std::vector<double> vx, vy, vz;   // velocities (m/s)
  // Orientation (unit quaternion w,x,y,z) and angular velocity (rad/s); empty unless the
  // formulation carries particle rotations (mps_song).
  std::vector<double> qw, qx, qy, qz, wx, wy, wz;
  double t = 0;
  long step = 0;
  bool has_rotation() const { return !qw.empty(); }
};

struct Forces {
  std::vector<double> fx, fy, fz;   // N
  std::vector<double> tx, ty, tz;   // N m (rotational formulations)
  void resize(std::size_t n, bool rot) {
    fx.assign(n, 0);
    fy.assign(n, 0);
    fz.assign(n, 0);
    if (rot) { tx.assign(n, 0); ty.assign(n, 0); tz.assign(n, 0); }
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

// The one loop over particles: every term's kernel runs inside it; OpenMP policy lives here.
template <typename Kernel>
inline void for_each_particle(std::size_t n, Kernel&& k) {
#pragma omp parallel for schedule(static)
  for (long i = 0; i < long(n); ++i) k(std::size_t(i));
}

// The same with a reduction of one double (energies, norms).
template <typename Kernel>
inline double sum_over_particles(std::size_t n, Kernel&& k) {
  double s = 0;
#pragma omp parallel for schedule(static) reduction(+ : s)
  for (long i = 0; i < long(n); ++i) s += k(std::size_t(i));
  return s;
}

}  // namespace lungmps::solver
