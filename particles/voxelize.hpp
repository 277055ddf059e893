#pragma once
// Label map -> particles on a uniform lattice of spacing S in the image's physical frame (the
// lattice axes are the image axes; the first lattice cell starts at the corner of voxel 0).
//
// A lattice cell becomes a particle when its label is one of `keep`:
//  * rule "centre": the label of the voxel that contains the cell centre (nearest voxel; a centre on
//    a face, edge or corner between voxels takes the most frequent of their labels, tissue first);
//  * rule "majority": the most frequent label among the voxels whose centres lie in the cell
//    (background counts; ties go to the smaller label value).
// Each particle carries id, reference position (mm), label, volume S^3, a surface flag (1: one of
// its 6 lattice neighbours is not a particle; kOpenSurface: one lies beyond the image edge, so the
// scan cut the tissue there, or on a side named open), an outward unit normal on
// the surface (the gradient of the signed distance of the kept mask when given, else the sum of
// the directions to the missing lattice neighbours), and its depth below the surface.
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "particles/grid.hpp"
#include "particles/particle_set.hpp"

namespace lungmps {

enum class LabelRule { centre, majority };

struct VoxelizeOptions {
  double spacing_mm = 5;
  std::vector<std::uint8_t> keep;  // empty: every non-zero label except 3 (airways)
  LabelRule rule = LabelRule::centre;
  // Open sides: unit directions in the patient frame (e.g. superior {0, 0, 1}) along which the scan
  // cut the tissue. A surface particle whose missing lattice neighbours lie that way, within
  // open_depth_mm (default one spacing) of the particles' extreme along it, is marked kOpenSurface.
  std::vector<Vec3d> open;
  double open_depth_mm = 0;
  // Tissue that reaches the edge of the image: open (true, the default: the scan cut it, it goes
  // on beyond) or an ordinary surface (false: the lung really ends there, e.g. a mask padded to its
  // box).
  bool border_open = true;
  // Whiskers: lattice nodes that are one site thick along at least `thin_axes` of the three lattice
  // axes (2: lines and isolated points; 1: sheets as well) are dropped, repeatedly, until none is
  // left; 0 keeps every node. They are staircase fragments of the label map a lattice can resolve
  // but a particle solid cannot carry (a line of particles slides and folds under a surface pull).
  int thin_axes = 0;
};

// Whether label l is tissue to keep: one of `keep`, or, with `keep` empty, any non-zero label but
// the airways (3).
bool kept_label(std::uint8_t l, const std::vector<std::uint8_t>& keep);

// sdf_mm: signed distance (mm, negative inside) of the kept mask on the label grid, or null.
ParticleSet voxelize(const LabelVolume& labels, const VoxelizeOptions& opt, const Volume<float>* sdf_mm);

// The lattice size voxelize would use (to check limits before allocating).
std::array<std::size_t, 3> lattice_size(const ImageGrid& g, double spacing_mm);

// Attaches markers: trilinear weights over the 8 lattice nodes around each marker that are
// particles (renormalised). A marker with no particle node around it is an InputError naming it.
void attach_markers(ParticleSet& ps, const ImageGrid& g, const std::vector<std::pair<std::string, Vec3d>>& markers);

// The inverse: the voxels of `grid` whose centres lie in the lattice cell (a cube of side
// spacing_mm along the lattice axes) of a particle with one of `labels`, as a 0/1 mask.
LabelVolume particle_mask(const ParticleSet& ps, const ImageGrid& grid, const std::vector<std::uint8_t>& labels);

// The eight voxels (linear indices) around a physical point and their trilinear weights, clamped
// to the grid; sample_trilinear and the solver's packed target fields interpolate through it.
struct TrilinearCell {
  std::size_t voxel[8];
  double weight[8];
};
TrilinearCell trilinear_cell(const ImageGrid& g, const Vec3d& p_mm);

// Trilinear interpolation of a float volume at a physical point (clamped to the grid).
double sample_trilinear(const Volume<float>& v, const Vec3d& p_mm);
// ... of a vector volume.
std::array<double, 3> sample_vector(const VectorVolume& v, const Vec3d& p_mm);

// --open's list of sides (superior, inferior, left, right, anterior, posterior) as outward LPS
// directions; UsageError naming an unknown side.
std::vector<Vec3d> parse_open_sides(const std::string& list);

// What voxelize reports of a particle set against its label map: particles, surface and open
// surface particles, their volume, bounding box (mm), markers, and per label its particles, surface
// particles, particle and mask volume (ml) and their ratio.
nlohmann::json particle_summary(const ParticleSet& ps, const LabelVolume& labels, double spacing_mm);

}  // namespace lungmps
