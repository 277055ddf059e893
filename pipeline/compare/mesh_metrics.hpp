#pragma once
// Measures on triangle meshes (Surface: points in mm, patient frame): the enclosed volume and the
// distance from points to a mesh, for comparing a moved surface with the end CT's surface without
// rasterising either (a label map pushed forward by a field has holes; the mesh has none).
#include <vector>

#include "pipeline/compare/surfaces.hpp"

namespace lungmps {

// The volume a closed, consistently oriented mesh encloses (ml): |sum over triangles of
// p0 . (p1 x p2)| / 6 (the divergence theorem), 0 for an empty mesh.
double mesh_volume_ml(const Surface& s);

// For each point of `from`, the distance (mm) to the nearest point of the triangles of `to` (the
// closest point on each nearby triangle; triangles binned in a grid of cells). Empty `to`: all inf.
std::vector<double> distance_to_mesh(const Surface& from, const Surface& to);

}  // namespace lungmps
