#pragma once
// The lattice sites of a particle set: each particle's integer coordinates along the set's lattice
// axes (from its first particle, in spacings), and the particle at a site. For what needs the
// lattice's own adjacency (its face neighbours) rather than the neighbour radius: the exposed cell
// faces a pressure acts on, the face-connected bodies a finite-element mesh of the cells keeps.
#include <array>
#include <cstddef>
#include <unordered_map>
#include <vector>

#include "particles/particle_set.hpp"

namespace lungmps {

class LatticeSites {
 public:
  using Site = std::array<long, 3>;
  static constexpr std::size_t npos = std::size_t(-1);
  explicit LatticeSites(const ParticleSet& ps);
  const Site& site(std::size_t i) const { return site_[i]; }
  // The particle at site s, or npos.
  std::size_t at(const Site& s) const {
    const auto it = index_.find(key(s));
    return it == index_.end() ? npos : it->second;
  }
  // Lattice axis a (0-2) as a unit vector in the patient frame.
  std::array<double, 3> axis(int a) const;

 private:
  static long long key(const Site& s) {
    constexpr long long off = 1 << 20;
    return ((s[0] + off) << 42) | ((s[1] + off) << 21) | (s[2] + off);
  }
  const ParticleSet& ps_;
  std::vector<Site> site_;
  std::unordered_map<long long, std::size_t> index_;
};

}  // namespace lungmps
