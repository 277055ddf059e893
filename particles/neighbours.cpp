#include "particles/neighbours.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "particles/error.hpp"

namespace lungmps {

NeighbourList build_neighbours(const double* x, const double* y, const double* z, std::size_t n, double radius, Rows rows) {
  NeighbourList nl;
  nl.rows = rows;
  nl.start.assign(n + 1, 0);
  if (n == 0) return nl;
  if (!(radius > 0)) throw UsageError("neighbour search: the radius must be positive");
  double lo[3] = {x[0], y[0], z[0]}, hi[3] = {x[0], y[0], z[0]};
  for (std::size_t i = 0; i < n; ++i) {
    const double p[3] = {x[i], y[i], z[i]};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  }
  // Cells at least as large as the radius (27 cells cover the sphere); a sparse set gets larger
  // cells so that the cell table stays small.
  double cell = radius;
  long dims[3];
  std::size_t ncell = 0;
  for (;;) {
    for (int a = 0; a < 3; ++a) dims[a] = std::max(1L, long(std::floor((hi[a] - lo[a]) / cell)) + 1);
    ncell = std::size_t(dims[0]) * std::size_t(dims[1]) * std::size_t(dims[2]);
    if (ncell <= 8 * n + (1u << 20)) break;
    cell *= 2;
  }
  auto cell_of = [&](std::size_t i, long c[3]) {
    const double p[3] = {x[i], y[i], z[i]};
    for (int a = 0; a < 3; ++a) c[a] = std::min(dims[a] - 1, long((p[a] - lo[a]) / cell));
  };
  // Counting sort of the points by cell.
  std::vector<std::uint32_t> cell_start(ncell + 1, 0), order(n);
  std::vector<std::uint32_t> cid(n);
  for (std::size_t i = 0; i < n; ++i) {
    long c[3];
    cell_of(i, c);
    cid[i] = std::uint32_t(c[0] + dims[0] * (c[1] + dims[1] * c[2]));
    ++cell_start[cid[i] + 1];
  }
  std::partial_sum(cell_start.begin(), cell_start.end(), cell_start.begin());
  {
    std::vector<std::uint32_t> fill(cell_start.begin(), cell_start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) order[fill[cid[i]]++] = std::uint32_t(i);
  }
  const double r2 = radius * radius * (1 + 1e-9);
  const bool upper = rows == Rows::upper;
  // Two passes over the same cells: count each row, then fill it in place in the final index array
  // (no per-particle vectors: the search's peak memory is the result plus the cell tables).
  auto for_each_neighbour = [&](std::size_t i, auto&& visit) {
    long c[3];
    cell_of(i, c);
    for (long dz = -1; dz <= 1; ++dz)
      for (long dy = -1; dy <= 1; ++dy)
        for (long dx = -1; dx <= 1; ++dx) {
          const long a = c[0] + dx, b = c[1] + dy, d = c[2] + dz;
          if (a < 0 || b < 0 || d < 0 || a >= dims[0] || b >= dims[1] || d >= dims[2]) continue;
          const std::size_t k = std::size_t(a + dims[0] * (b + dims[1] * d));
          for (std::uint32_t q = cell_start[k]; q < cell_start[k + 1]; ++q) {
            const std::uint32_t j = order[q];
            if (j == i || (upper && j < i)) continue;
            const double ex = x[j] - x[i], ey = y[j] - y[i], ez = z[j] - z[i];
            if (ex * ex + ey * ey + ez * ez <= r2) visit(j);
          }
        }
  };
#pragma omp parallel for schedule(dynamic, 256)
  for (long ii = 0; ii < long(n); ++ii) {
    std::uint64_t count = 0;
    for_each_neighbour(std::size_t(ii), [&](std::uint32_t) { ++count; });
    nl.start[std::size_t(ii) + 1] = count;
  }
  std::partial_sum(nl.start.begin(), nl.start.end(), nl.start.begin());
  nl.index.resize(nl.start[n]);
#pragma omp parallel for schedule(dynamic, 256)
  for (long ii = 0; ii < long(n); ++ii) {
    const std::size_t i = std::size_t(ii);
    auto* out = nl.index.data() + nl.start[i];
    std::size_t k = 0;
    for_each_neighbour(i, [&](std::uint32_t j) { out[k++] = j; });
    std::sort(out, out + k);
  }
  return nl;
}

NeighbourList full_rows(const NeighbourList& up) {
  if (up.rows != Rows::upper) throw UsageError("full_rows: the list already has full rows");
  const std::size_t n = up.size();
  NeighbourList nl;
  nl.start.assign(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    nl.start[i + 1] += up.count(i);
    for (auto q = up.start[i]; q < up.start[i + 1]; ++q) ++nl.start[std::size_t(up.index[q]) + 1];
  }
  std::partial_sum(nl.start.begin(), nl.start.end(), nl.start.begin());
  nl.index.resize(nl.start[n]);
  // Rows i ascending: each row's lower part is filled in increasing order, before its upper part.
  std::vector<std::uint64_t> fill(nl.start.begin(), nl.start.end() - 1);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t lower = std::size_t(nl.start[i + 1] - nl.start[i]) - up.count(i);
    std::copy(up.index.begin() + long(up.start[i]), up.index.begin() + long(up.start[i + 1]), nl.index.begin() + long(nl.start[i] + lower));
    for (auto q = up.start[i]; q < up.start[i + 1]; ++q) nl.index[fill[up.index[q]]++] = std::uint32_t(i);
  }
  return nl;
}

}  // namespace lungmps
