#pragma once
// Fixed-radius neighbour search with a cell list (cell size = radius, 27 cells), built once in
// the reference configuration and stored as compressed rows (CSR): the neighbours of i are
// index[start[i] .. start[i+1]), sorted, without i itself. The lists are symmetric.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace lungmps {

struct NeighbourList {
  std::vector<std::uint64_t> start;  // size n + 1
  std::vector<std::uint32_t> index;
  std::size_t size() const { return start.empty() ? 0 : start.size() - 1; }
  std::size_t count(std::size_t i) const { return std::size_t(start[i + 1] - start[i]); }
  std::size_t pairs() const { return index.size(); }
};

// Neighbours within `radius` (|x_j - x_i| <= radius, with a relative tolerance of 1e-9 so lattice
// points exactly on the sphere are included) of n points given as separate coordinate arrays.
NeighbourList build_neighbours(const double* x, const double* y, const double* z, std::size_t n, double radius);

}  // namespace lungmps
