#pragma once
// Fixed-radius neighbour search with a cell list (cell size = radius, 27 cells), built once in
// the reference configuration and stored as compressed rows (CSR): the neighbours of i are
// index[start[i] .. start[i+1]), sorted, without i itself. Full rows are symmetric (j in row i iff
// i in row j); upper rows keep only j > i, each pair once, half the memory (the solver's pair
// loops visit each pair once and update both ends).
#include <cstddef>
#include <cstdint>
#include <vector>

namespace lungmps {

enum class Rows { full, upper };

struct NeighbourList {
  std::vector<std::uint64_t> start;  // size n + 1
  std::vector<std::uint32_t> index;
  Rows rows = Rows::full;
  std::size_t size() const { return start.empty() ? 0 : start.size() - 1; }
  std::size_t count(std::size_t i) const { return std::size_t(start[i + 1] - start[i]); }
  std::size_t entries() const { return index.size(); }
  // Distinct pairs {i, j}: the entries of upper rows, half those of full rows.
  std::size_t pairs() const { return rows == Rows::upper ? index.size() : index.size() / 2; }
};

// Neighbours within `radius` (|x_j - x_i| <= radius, with a relative tolerance of 1e-9 so lattice
// points exactly on the sphere are included) of n points given as separate coordinate arrays.
NeighbourList build_neighbours(const double* x, const double* y, const double* z, std::size_t n, double radius, Rows rows = Rows::full);

// f(i, j, q) once per entry q of the list (j = index[q] in row i), rows in order, sequentially: for
// an upper list, once per pair i < j (the setup's sums that add each pair's term to both ends).
template <typename F>
void for_each_pair(const NeighbourList& nb, F&& f) {
  for (std::size_t i = 0; i < nb.size(); ++i)
    for (auto q = nb.start[i]; q < nb.start[i + 1]; ++q) f(i, std::size_t(nb.index[q]), q);
}

// Removes the entries q (j = index[q] in row i) for which drop(i, j) is true, keeping the rows'
// order; returns how many were removed (e.g. the pairs between two lungs, which are separate bodies).
template <typename Drop>
std::size_t drop_pairs(NeighbourList& nb, Drop&& drop) {
  std::uint64_t w = 0, removed = 0;
  for (std::size_t i = 0; i < nb.size(); ++i) {
    const auto q0 = nb.start[i], q1 = nb.start[i + 1];
    nb.start[i] = w;
    for (auto q = q0; q < q1; ++q) {
      if (drop(i, std::size_t(nb.index[q]))) {
        ++removed;
        continue;
      }
      nb.index[w++] = nb.index[q];
    }
  }
  if (nb.size()) nb.start[nb.size()] = w;
  nb.index.resize(w);
  return std::size_t(removed);
}

// The full rows of an upper list (each row: the lower neighbours, then the upper ones, sorted).
NeighbourList full_rows(const NeighbourList& upper);

}  // namespace lungmps
