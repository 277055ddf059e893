// The target_surface load's scene keys and its build (see loads/target_surface.hpp for its
// equation): the target fields of the caller carried onto the pulled particles, the stiffness per
// particle, the morph and the open faces.
#include "solver/loads/target_surface.hpp"

#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/units.hpp"
#include "particles/voxelize.hpp"
#include "solver/loads/loads.hpp"
#include "solver/loads/nodal_load.hpp"

namespace lungmps::solver {

namespace {

std::unique_ptr<LoadSpec> read(ConfigReader& l, const SceneReadContext&) {
  auto s = std::make_unique<TargetSurfaceSpec>();
  s->stiffness_pa_per_mm = l.required_number("stiffness_pa_per_mm", Range::positive(),
                                             "traction (Pa) per mm between a surface particle and its label's target surface");
  s->interface_stiffness_pa_per_mm =
      l.number("interface_stiffness_pa_per_mm", 0, Range::non_negative(),
               "the stiffness on a particle pulled at an interface inside the body (a tumor's boundary with the lung "
               "around it; 0: stiffness_pa_per_mm): a small embedded body pulled as stiffly as the pleura is strained "
               "out of its own volume");
  s->max_pull_mm = l.number("max_pull_mm", 0, Range::non_negative(),
                            "the traction saturates at stiffness x this distance (mm; 0: no limit), so that a particle whose "
                            "target disagrees with its neighbours' (a thin wedge of tissue, a fold) is not crushed");
  s->support_exponent = l.number("support_exponent", 0, Range::closed(0, 4),
                                 "the pull on a particle never exceeds a flat face particle's saturated pull (stiffness x "
                                 "max_pull_mm x dl^2) times (n_i / n_face)^p, n_i its reference number density and n_face the "
                                 "median of the pulled surface: a corner or ridge particle, whose area is large and whose support "
                                 "small, is not pulled off the body (0: no cap)");
  s->relief_ratio = l.number("relief_ratio", 0, Range::half_open(0, 1),
                             "strain relief: the pull on a particle fades linearly to zero as its most compressed pair goes "
                             "from this ratio of its reference length to the stability limit min_stretch (and its most "
                             "stretched pair from 1 / this ratio to max_stretch), so that tissue the target would crush or "
                             "tear lags its target instead of stopping the run (0: off)");
  s->morph = l.text("morph", "blend",
                    "how the target moves from the start to the end surface: blend (the level sets of (1 - s) d_start + "
                    "s d_end), displacement (the start surface carried by s u of --target-displacement, a registration "
                    "of the two label maps, handing over to the end surface as s^4: an edge that moves further than it is "
                    "thick moves instead of thinning) or affine (the start surface carried by each label's global map of "
                    "--alignment, lungmps-align's, blended into the end surface along the way: the pull carries only the "
                    "residual the map leaves)");
  s->open_faces = l.choice("open_faces", "free", {"free", "aligned"},
                           "the faces the scan cut (surface 2, open): free (no pull) or aligned (morph affine: each pulled to where "
                           "its label's global map carries it, the tissue beyond the cut moving as the map says)");
  if (s->morph != "blend" && s->morph != "displacement" && s->morph != "affine")
    l.fail("morph", "= \"" + s->morph + "\" is not one of: blend, displacement, affine");
  return s;
}

}  // namespace

LoadEntry target_surface_entry() {
  return {"target_surface",
          "each surface particle pulled to its label's target surface (`--target-labels`) at `stiffness_pa_per_mm`, sliding free; "
          "`max_pull_mm`, `interface_stiffness_pa_per_mm`, `support_exponent`, `relief_ratio`, `morph` blend or displacement",
          read};
}

std::unique_ptr<Load> TargetSurfaceSpec::build(BuildContext& ctx) const {
  const Model& m = ctx.model;
  const std::size_t n = m.n;
  const auto take = region_mask(ctx, region);
  const auto& A = ctx.basis.area();
  if (!ctx.targets || ctx.targets->labels.empty())
    throw UsageError(ctx.where + " needs a target: give the end-state labels (--target-labels)");
  const auto& T = *ctx.targets;
  const bool has_start = T.start_sdf_mm.size() == T.labels.size();
  if (!T.via_sdf_mm.empty() && !has_start)
    throw UsageError(ctx.where + ": targets on the way (phases) need the start surfaces (--start-labels)");
  for (const auto& v : T.via_sdf_mm)
    if (v.size() != T.labels.size())
      throw UsageError("TargetSurfaces: a via target has " + std::to_string(v.size()) + " fields for " + std::to_string(T.labels.size()) +
                       " labels");
  if (!ctx.packed) {
    ctx.packed = std::make_shared<PackedTargets>();
    // The box the pulled particles can reach: their start positions and the end surfaces of
    // their labels, grown by 20 mm; the fields are packed on it only (end fields first, then
    // the start fields, in label order).
    double lo_mm[3] = {1e300, 1e300, 1e300}, hi_mm[3] = {-1e300, -1e300, -1e300};
    auto grow_box = [&](const Vec3d& p) {
      for (int a = 0; a < 3; ++a) {
        lo_mm[a] = std::min(lo_mm[a], p[std::size_t(a)]);
        hi_mm[a] = std::max(hi_mm[a], p[std::size_t(a)]);
      }
    };
    for (std::size_t i = 0; i < n; ++i)
      if (ctx.ps.surface[i] && T.index_of(ctx.ps.label[i]) < T.labels.size()) grow_box(ctx.ps.position(i));
    auto grow_inside = [&](const Volume<float>& f) {  // the voxels inside a target surface
      for (std::size_t k = 0; k < f.grid.size[2]; ++k)
        for (std::size_t j = 0; j < f.grid.size[1]; ++j)
          for (std::size_t i = 0; i < f.grid.size[0]; ++i)
            if (f.at(i, j, k) <= 0) grow_box(f.grid.to_physical(double(i), double(j), double(k)));
    };
    for (const auto& f : T.sdf_mm) grow_inside(f);
    for (const auto& v : T.via_sdf_mm)
      for (const auto& f : v) grow_inside(f);
    // The box on each field's own grid (the start fields may lie on another than the end's).
    auto index_box = [&](const ImageGrid& g, std::array<long, 3>& blo, std::array<long, 3>& bhi) {
      blo = {0, 0, 0};
      bhi = {long(g.size[0]), long(g.size[1]), long(g.size[2])};
      if (!(lo_mm[0] <= hi_mm[0])) return;
      double ilo[3] = {1e300, 1e300, 1e300}, ihi[3] = {-1e300, -1e300, -1e300};
      for (int c = 0; c < 8; ++c) {
        const Vec3d p{(c & 1 ? hi_mm[0] + 20 : lo_mm[0] - 20), (c & 2 ? hi_mm[1] + 20 : lo_mm[1] - 20),
                      (c & 4 ? hi_mm[2] + 20 : lo_mm[2] - 20)};
        const auto idx = g.to_index(p);
        for (int a = 0; a < 3; ++a) {
          ilo[a] = std::min(ilo[a], idx[a]);
          ihi[a] = std::max(ihi[a], idx[a]);
        }
      }
      for (int a = 0; a < 3; ++a) {
        blo[std::size_t(a)] = std::clamp(long(std::floor(ilo[a])), 0L, long(g.size[std::size_t(a)]) - 1);
        bhi[std::size_t(a)] = std::clamp(long(std::ceil(ihi[a])) + 1, blo[std::size_t(a)] + 1, long(g.size[std::size_t(a)]));
      }
    };
    auto pack = [&](const Volume<float>& f) {
      std::array<long, 3> blo, bhi;
      index_box(f.grid, blo, bhi);
      ctx.packed->fields.emplace_back(f, blo, bhi);
    };
    for (const auto& f : T.sdf_mm) pack(f);
    if (has_start)
      for (const auto& f : T.start_sdf_mm) pack(f);
    for (const auto& v : T.via_sdf_mm)  // then the via targets, each in label order
      for (const auto& f : v) pack(f);
  }
  PackedTargets& pk = *ctx.packed;
  auto tl = std::make_unique<TargetSurfaceLoad>();
  tl->packed = ctx.packed;
  tl->model = &ctx.model;
  tl->n_via = T.via_sdf_mm.size();
  tl->profile = profile;
  tl->k_pa_per_m = units::per_mm_to_si(stiffness_pa_per_mm);
  tl->max_pull_m = units::mm_to_si(max_pull_mm);
  tl->morph = has_start;
  if (morph == "displacement") {
    if (!ctx.displacement_mm || ctx.displacement_mm->data.empty())
      throw UsageError(ctx.where + " morph \"displacement\" needs a displacement field: give --target-displacement");
    if (!has_start) throw UsageError(ctx.where + " morph \"displacement\" needs the start surfaces (TargetSurfaces::start_sdf_mm)");
    if (!T.via_sdf_mm.empty())
      throw UsageError(ctx.where + " morph \"displacement\" carries one start -> end leg: give one target, not phases");
    if (pk.path.data.empty()) pk.path = *ctx.displacement_mm;
    tl->path = &pk.path;
  }
  if (open_faces == "aligned" && morph != "affine") throw UsageError(ctx.where + ": open_faces \"aligned\" needs morph \"affine\"");
  if (morph == "affine") {
    if (T.alignment.size() != T.labels.size())
      throw UsageError(ctx.where + " morph \"affine\" needs each target label's global map: give --alignment (lungmps-align)");
    if (!has_start) throw UsageError(ctx.where + " morph \"affine\" needs the start surfaces (--start-labels)");
    if (!T.via_sdf_mm.empty()) throw UsageError(ctx.where + " morph \"affine\" carries one start -> end leg: give one target, not phases");
    if (pk.alignment.empty()) pk.alignment = T.alignment;
  }
  const bool clear = T.clearance_mm > 0 && !T.airway_distance_mm.data.empty();
  if (support_exponent > 0 && !(max_pull_mm > 0))
    throw UsageError(ctx.where + ": support_exponent needs max_pull_mm > 0 (the face pull it scales)");
  // Per particle: the sum of the unit directions to its lattice face neighbours of another label
  // (each pair once, to both ends with opposite signs); only with start fields.
  std::vector<double> face_dirs;
  if (has_start) {
    const double face2 = 1.01 * m.dl * m.dl;
    face_dirs.assign(3 * n, 0.0);
    for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
      if (ctx.ps.label[j] == ctx.ps.label[i]) return;
      const double r[3] = {m.X[j] - m.X[i], m.Y[j] - m.Y[i], m.Z[j] - m.Z[i]};
      const double r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
      if (r2 > face2) return;
      const double len = std::sqrt(r2);
      for (int a = 0; a < 3; ++a) {
        face_dirs[3 * i + std::size_t(a)] += r[a] / len;
        face_dirs[3 * j + std::size_t(a)] -= r[a] / len;
      }
    });
  }
  for (std::size_t i = 0; i < n; ++i) {
    const bool open = ctx.ps.surface[i] == kOpenSurface;
    if (!take[i] || (open && !(open_faces == "aligned" && morph == "affine"))) continue;
    const std::size_t k = T.index_of(ctx.ps.label[i]);
    if (k == T.labels.size()) continue;
    // A particle on the body's surface has the consistent area vector of a unit pressure. One
    // inside the body but on the boundary of its own label (a tumor in a lung: a face
    // neighbour of another label) has the lattice's, dl^2 times the sum of the unit directions
    // to those neighbours, with that direction as its normal; it is pulled only with start
    // fields, and only where it lies on its label's own start surface (within one spacing), so
    // that the lung around an embedded tumor (inside the lung's filled surface) is not.
    double area = 0, nrm[3] = {ctx.ps.nx[i], ctx.ps.ny[i], ctx.ps.nz[i]};
    if (ctx.ps.surface[i]) {
      area = A.norm(i);
    } else if (has_start) {
      const double* lat = &face_dirs[3 * i];
      const double len = std::sqrt(lat[0] * lat[0] + lat[1] * lat[1] + lat[2] * lat[2]);
      if (len < 1e-9) continue;
      area = m.dl * m.dl * len;
      for (int a = 0; a < 3; ++a) nrm[a] = lat[a] / len;
    }
    if (!(area > 0)) continue;
    if (!ctx.ps.surface[i] && interface_stiffness_pa_per_mm > 0) area *= interface_stiffness_pa_per_mm / stiffness_pa_per_mm;
    const GradientField* f0 = has_start ? &pk.fields[T.labels.size() + k] : nullptr;
    double phi0_mm = 0;
    if (f0) {
      double g[3];
      phi0_mm = f0->at(ctx.ps.position(i), g);
    }
    if (!ctx.ps.surface[i] && phi0_mm < -ctx.ps.spacing_mm) continue;
    if (clear && sample_trilinear(T.airway_distance_mm, ctx.ps.position(i)) < T.clearance_mm) continue;
    tl->idx.push_back(std::uint32_t(i));
    tl->area.push_back(area);
    tl->depth.push_back(units::mm_to_si(double(ctx.ps.depth_mm[i])));
    tl->sdf.push_back(&pk.fields[k]);
    if (f0) {
      tl->sdf0.push_back(f0);
      tl->phi0.push_back(units::mm_to_si(phi0_mm));
    }
    for (std::size_t v = 0; v < tl->n_via; ++v) tl->via.push_back(&pk.fields[(2 + v) * T.labels.size() + k]);
    if (!pk.alignment.empty() && morph == "affine") tl->affine.push_back(&pk.alignment[k]);
    if (open_faces == "aligned" && morph == "affine") {
      tl->open_at.push_back({open, ctx.ps.position(i)});
      if (open) ++tl->open;
    }
    tl->nx.push_back(nrm[0]);
    tl->ny.push_back(nrm[1]);
    tl->nz.push_back(nrm[2]);
    if (!ctx.ps.surface[i]) ++tl->interface;
  }
  if (tl->idx.empty()) throw UsageError(ctx.where + ": no surface particle has a label present in the target labels");
  if (support_exponent > 0) {
    // The support cap: n_face, the median number density of the pulled body-surface particles
    // (a flat face's), and each particle's saturated pull scaled by (n_i / n_face)^p.
    const auto& ndens = m.number_density;
    std::vector<double> nf;
    for (auto i : tl->idx)
      if (ctx.ps.surface[i]) nf.push_back(ndens[i]);
    if (nf.empty())
      for (auto i : tl->idx) nf.push_back(ndens[i]);
    std::nth_element(nf.begin(), nf.begin() + long(nf.size() / 2), nf.end());
    const double n_face = nf[nf.size() / 2];
    const double face = tl->k_pa_per_m * tl->max_pull_m * m.dl * m.dl;
    for (auto i : tl->idx) tl->max_force_n.push_back(face * std::pow(std::min(1.0, ndens[i] / n_face), support_exponent));
  }
  if (relief_ratio > 0) {
    if (!(relief_ratio > ctx.scene.min_stretch && 1 / relief_ratio < ctx.scene.max_stretch))
      throw UsageError(ctx.where + ": relief_ratio " + format_number(relief_ratio) +
                       " must lie between the stability limits: above min_stretch " + format_number(ctx.scene.min_stretch) +
                       " and with 1 / relief_ratio below max_stretch " + format_number(ctx.scene.max_stretch));
    tl->relief_on = relief_ratio;
    tl->relief_lo = ctx.scene.min_stretch;
    tl->relief_hi = ctx.scene.max_stretch;
    // Each pulled particle's row of the full neighbour list (m.pairs holds each pair once).
    const NeighbourList full = full_rows(m.pairs);
    tl->nb_start.assign(1, 0);
    for (auto i : tl->idx) {
      for (auto e = full.start[i]; e < full.start[i + 1]; ++e) {
        const auto j = full.index[e];
        const double rx = m.X[j] - m.X[i], ry = m.Y[j] - m.Y[i], rz = m.Z[j] - m.Z[i];
        tl->nb_index.push_back(j);
        tl->nb_inv_r02.push_back(float(1 / (rx * rx + ry * ry + rz * rz)));
      }
      tl->nb_start.push_back(tl->nb_index.size());
    }
    tl->relief.assign(tl->idx.size(), 1.0);
  }
  return tl;
}

}  // namespace lungmps::solver
