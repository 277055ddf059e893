// A target's signed distance packed with its gradient (loads/target_surface.hpp).
#include "particles/voxelize.hpp"
#include "solver/loads/target_surface.hpp"

namespace lungmps::solver {

GradientField::GradientField(const Volume<float>& f, const std::array<long, 3>& lo, const std::array<long, 3>& hi) : grid(f.grid) {
  const auto& src = f.grid;
  for (int a = 0; a < 3; ++a) grid.size[std::size_t(a)] = std::size_t(hi[std::size_t(a)] - lo[std::size_t(a)]);
  grid.origin = src.to_physical(double(lo[0]), double(lo[1]), double(lo[2]));
  v.resize(4 * grid.size[0] * grid.size[1] * grid.size[2]);
#pragma omp parallel for schedule(static)
  for (long k = lo[2]; k < hi[2]; ++k)
    for (long j = lo[1]; j < hi[1]; ++j)
      for (long i = lo[0]; i < hi[0]; ++i) {
        double di[3];  // per mm along each image axis of the source grid
        central_difference(f, i, j, k, di);
        float* o = &v[4 * grid.linear(std::size_t(i - lo[0]), std::size_t(j - lo[1]), std::size_t(k - lo[2]))];
        o[0] = f.at(std::size_t(i), std::size_t(j), std::size_t(k));
        for (int r = 0; r < 3; ++r) {
          double s = 0;
          for (int a = 0; a < 3; ++a) s += src.direction[std::size_t(r) * 3 + std::size_t(a)] * di[a];
          o[1 + r] = float(s);
        }
      }
}

}  // namespace lungmps::solver
