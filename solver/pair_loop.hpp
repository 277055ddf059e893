#pragma once
// The one loop over pairs, each pair once: for a kernel whose pair term is antisymmetric (a force
// f_ij = -f_ji) or symmetric (a volumetric-strain term), the pair is evaluated for i < j and both
// ends are updated, which halves the arithmetic of a gather over all neighbours of every particle.
//
// Races: the particles are split into contiguous index slabs (lattice order puts a z-layer range in
// each); when no pair spans more than two adjacent slabs (checked once, in the reference
// configuration), the even slabs run side by side, then the odd ones, and a slab only writes to
// itself and the next one. Each slab's order is fixed, so results are bit-identical run to run at
// one thread count. A set too thin for 2T slabs gets fewer (down to one: sequential).
#include <omp.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "particles/error.hpp"
#include "particles/neighbours.hpp"

namespace lungmps::solver {

class PairLoop {
 public:
  PairLoop() = default;
  PairLoop(const NeighbourList& nb, int threads) { build(nb, threads); }

  // `nb` must have upper rows (Model::pairs).
  void build(const NeighbourList& nb, int threads) {
    if (nb.rows != Rows::upper) throw UsageError("PairLoop: the neighbour list must have upper rows (each pair once)");
    nb_ = &nb;
    const std::size_t n = nb.size();
    for (long ns = 2L * std::max(1, threads); ns >= 1; ns -= (ns > 2 ? 2 : 1)) {
      bounds_.assign(std::size_t(ns) + 1, 0);
      for (long s = 0; s <= ns; ++s) bounds_[std::size_t(s)] = n * std::size_t(s) / std::size_t(ns);
      if (ns == 1 || spans_at_most_two()) break;
    }
  }
  std::size_t slabs() const { return bounds_.empty() ? 0 : bounds_.size() - 1; }

  // k(i, q0, q1) once per particle i with its upper slots [q0, q1) (the pairs i < j of its row),
  // for kernels that work on a row at a time (gather, compute in SIMD lanes, scatter).
  template <typename Kernel>
  void run_rows(Kernel&& k) const {
    const auto& nb = *nb_;
    const long ns = long(slabs());
    for (long phase = 0; phase < 2; ++phase) {
#pragma omp parallel for schedule(static, 1)
      for (long s = phase; s < ns; s += 2)
        for (std::size_t i = bounds_[std::size_t(s)]; i < bounds_[std::size_t(s) + 1]; ++i) k(i, nb.start[i], nb.start[i + 1]);
    }
  }
  // The same with N sums: k(i, q0, q1, acc) adds to acc (std::array<double, N>); the sums of each
  // slab are added in slab order, so the result is bit-identical run to run.
  template <std::size_t N, typename Kernel>
  std::array<double, N> sum_rows(Kernel&& k) const {
    const auto& nb = *nb_;
    const long ns = long(slabs());
    std::vector<std::array<double, N>> part(std::size_t(ns), std::array<double, N>{});
    for (long phase = 0; phase < 2; ++phase) {
#pragma omp parallel for schedule(static, 1)
      for (long s = phase; s < ns; s += 2) {
        std::array<double, N> acc{};
        for (std::size_t i = bounds_[std::size_t(s)]; i < bounds_[std::size_t(s) + 1]; ++i) k(i, nb.start[i], nb.start[i + 1], acc);
        part[std::size_t(s)] = acc;
      }
    }
    std::array<double, N> sum{};
    for (const auto& a : part)
      for (std::size_t c = 0; c < N; ++c) sum[c] += a[c];
    return sum;
  }

 private:
  bool spans_at_most_two() const {
    const auto& nb = *nb_;
    std::size_t s = 0;
    for (std::size_t i = 0; i < nb.size(); ++i) {
      while (i >= bounds_[s + 1]) ++s;
      const std::size_t limit = s + 2 < bounds_.size() ? bounds_[s + 2] : nb.size();
      for (auto q = nb.start[i]; q < nb.start[i + 1]; ++q)
        if (nb.index[q] >= limit) return false;
    }
    return true;
  }
  const NeighbourList* nb_ = nullptr;
  std::vector<std::size_t> bounds_;
};

}  // namespace lungmps::solver
