#include "pipeline/simulate/target_fields.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/labels.hpp"
#include "particles/voxelize.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"
#include "solver/loads/target_surface.hpp"

namespace lungmps {

std::vector<bool> pulled_labels(const solver::SceneConfig& sc) {
  std::vector<bool> pulled(256, false);
  for (const auto* ld : sc.loads_of<solver::TargetSurfaceSpec>()) {
    if (ld->region.labels.empty()) std::fill(pulled.begin(), pulled.end(), true);
    for (long l : ld->region.labels)
      if (l >= 0 && l < 256) pulled[std::size_t(l)] = true;
  }
  return pulled;
}

solver::TargetSurfaces build_target_surfaces(const ParticleSet& ps, const std::vector<bool>& pulled, TargetMaps maps,
                                             const std::function<void(const std::string&)>& info) {
  solver::TargetSurfaces targets;
  LabelVolume& end = maps.end;
  LabelVolume& start_labels = maps.start;
  std::vector<LabelVolume>& via = maps.via;
  targets.via_sdf_mm.resize(via.size());
  std::vector<bool> in_particles(256, false);
  for (auto l : ps.label) in_particles[l] = true;
  // The fields are needed near the pulled tissue only: the maps are cropped to the box of the
  // pulled labels' voxels (end, start, the phases) and the particles, grown by 40 mm (the
  // pleural closing's 10 mm, the 20 mm about the surfaces the solver keeps of the fields, and
  // a margin), and each label's fields are computed in its own such box, +far outside it
  // (a label's particles read its own fields only). Inside a box every distance is the full
  // grid's (all the label's voxels lie inside, with a ring of background about them), so the
  // run is the same bits (sample_ct's final state, byte for byte) in a fraction of the set-up.
  std::array<long, 3> margin;
  for (int a = 0; a < 3; ++a) margin[std::size_t(a)] = long(std::ceil(40.0 / end.grid.spacing[std::size_t(a)]));
  auto box_of = [&](const std::function<bool(std::uint8_t)>& take) {
    LabelVolume keep(end.grid);
    auto mark = [&](const LabelVolume& v) {
      for (std::size_t q = 0; q < v.data.size(); ++q)
        if (take(v.data[q])) keep.data[q] = 1;
    };
    mark(end);
    for (const auto& v : via) mark(v);
    // The start map's voxels where they fall on the end grid (it may lie on another).
    const auto& sg = start_labels.grid;
    for (std::size_t k = 0; k < sg.size[2] && !start_labels.data.empty(); ++k)
      for (std::size_t j = 0; j < sg.size[1]; ++j)
        for (std::size_t i = 0; i < sg.size[0]; ++i) {
          std::size_t q;
          if (take(start_labels.at(i, j, k)) && end.grid.nearest_voxel(sg.to_physical(double(i), double(j), double(k)), &q))
            keep.data[q] = 1;
        }
    for (std::size_t i = 0; i < ps.size(); ++i) {
      std::size_t q;
      if (take(ps.label[i]) && end.grid.nearest_voxel(ps.position(i), &q)) keep.data[q] = 1;
    }
    return seg::bounding_box(keep, margin);
  };
  // The start map keeps its own grid (a scan of another extent or orientation: the end map may not
  // hold the start lungs at all): its fields are computed in boxes of their own.
  auto start_box_of = [&](std::uint8_t l) {
    std::array<long, 3> m;
    for (int a = 0; a < 3; ++a) m[std::size_t(a)] = long(std::ceil(40.0 / start_labels.grid.spacing[std::size_t(a)]));
    LabelVolume keep(start_labels.grid);
    for (std::size_t q = 0; q < start_labels.data.size(); ++q)
      if (start_labels.data[q] == l) keep.data[q] = 1;
    for (std::size_t i = 0; i < ps.size(); ++i) {
      std::size_t q;
      if (ps.label[i] == l && start_labels.grid.nearest_voxel(ps.position(i), &q)) keep.data[q] = 1;
    }
    return seg::bounding_box(keep, m);
  };
  if (const auto box = box_of([&](std::uint8_t l) { return bool(pulled[l]); }); !box.empty()) {
    end = seg::crop(end, box);
    for (auto& v : via) v = seg::crop(v, box);
  }
  constexpr float far_mm = 1e4f;
  auto embed = [&](const Volume<float>& sub, const seg::Box& b, const ImageGrid* on = nullptr) {
    Volume<float> full(on ? *on : end.grid);
    std::fill(full.data.begin(), full.data.end(), far_mm);
    seg::paste(full, sub, b);
    return full;
  };
  std::vector<std::size_t> cnt(256, 0);
  for (auto l : end.data) ++cnt[l];
  // The pleural surface: a label with its airway canals and vessel gaps closed (10 mm) and
  // filled, so that particles are pulled to the outer surface only; start and end alike.
  auto pleural = [](const LabelVolume& m) { return seg::fill_holes(seg::closing(m, 10.0)); };
  for (int l = 1; l < 256; ++l) {
    if (!cnt[std::size_t(l)] || !in_particles[std::size_t(l)] || !pulled[std::size_t(l)]) continue;
    targets.labels.push_back(std::uint8_t(l));
    const auto b = box_of([l](std::uint8_t x) { return x == l; });
    auto field = [&](const LabelVolume& mask) { return embed(seg::surface_signed_distance_mm(mask), b); };
    targets.sdf_mm.push_back(field(pleural(seg::select_label(seg::crop(end, b), std::uint8_t(l)))));
    for (std::size_t m = 0; m < via.size(); ++m) {
      const auto mask = pleural(seg::select_label(seg::crop(via[m], b), std::uint8_t(l)));
      if (std::find(mask.data.begin(), mask.data.end(), std::uint8_t(1)) == mask.data.end())
        throw InputError(maps.via_files[m] + ": has no voxel of label " + std::to_string(l) +
                         ", which the particles carry and the last phase has");
      targets.via_sdf_mm[m].push_back(field(mask));
    }
    // The start surface of the same label: from the start label map when given (on the end
    // grid), so that the particles keep their offsets from the true start surface and move by
    // the surface's motion; otherwise from the particles themselves (their lattice cells on the
    // end grid, smoothed over half a spacing). The target moves from it to the end surface
    // along the load's profile.
    if (!start_labels.data.empty()) {
      const auto bs = start_box_of(std::uint8_t(l));
      const auto start = bs.empty() ? LabelVolume() : pleural(seg::select_label(seg::crop(start_labels, bs), std::uint8_t(l)));
      if (std::find(start.data.begin(), start.data.end(), std::uint8_t(1)) == start.data.end())
        throw InputError(maps.start_file + ": has no voxel of label " + std::to_string(l) +
                         ", which the particles carry and a target_surface load pulls (give the label map the particles came from)");
      targets.start_sdf_mm.push_back(embed(seg::surface_signed_distance_mm(start), bs, &start_labels.grid));
      // The particles must have come from this map: each of this label's particles lies inside
      // its start surface (its cell centre within the label; allow one spacing for the
      // lattice's staircase and dropped thin tissue).
      std::size_t outside = 0, of = 0;
      for (std::size_t i = 0; i < ps.size(); ++i) {
        if (ps.label[i] != l) continue;
        ++of;
        outside += sample_trilinear(targets.start_sdf_mm.back(), ps.position(i)) > ps.spacing_mm;
      }
      if (outside > of / 20)
        throw InputError(maps.start_file + ": " + std::to_string(outside) + " of the " + std::to_string(of) + " particles of label " +
                         std::to_string(l) + " lie more than one spacing outside its label " + std::to_string(l) +
                         " (give the label map the particles came from)");
    } else {
      const auto start = pleural(particle_mask(ps, seg::box_grid(end.grid, b), {std::uint8_t(l)}));
      targets.start_sdf_mm.push_back(embed(seg::gaussian_smooth(seg::surface_signed_distance_mm(start), 0.5 * ps.spacing_mm), b));
    }
    {
      // How far the end surface lies outside the start surface, over this label's surface particles.
      double sum = 0, sum_abs = 0;
      std::size_t k = 0;
      for (std::size_t i = 0; i < ps.size(); ++i) {
        if (ps.label[i] != l || ps.surface[i] != 1) continue;
        const double d =
            sample_trilinear(targets.start_sdf_mm.back(), ps.position(i)) - sample_trilinear(targets.sdf_mm.back(), ps.position(i));
        sum += d;
        sum_abs += std::fabs(d);
        ++k;
      }
      if (k)
        info("target surface for label " + std::to_string(l) + ": the end surface lies " + std::to_string(sum / double(k)) +
             " mm outside the start surface on average over " + std::to_string(k) + " surface particles (mean |.| " +
             std::to_string(sum_abs / double(k)) + " mm)");
    }
    info("target surface for label " + std::to_string(l) + ": " +
         std::to_string(double(cnt[std::size_t(l)]) * end.grid.voxel_volume_mm3() / 1000) + " ml");
  }
  if (targets.labels.empty()) throw InputError(maps.end_file + ": shares no label with the particles that a target_surface load pulls");
  if (!via.empty()) info("target surface: " + std::to_string(via.size() + 1) + " phases in order, each leg an equal share of the profile");
  if (cnt[3]) {
    targets.airway_distance_mm = seg::signed_distance_mm(seg::select_label(end, 3));
    targets.clearance_mm = 10;
    info("target surface: particles within 10 mm of the airways are not pulled");
  }
  return targets;
}

TargetMaps read_target_maps(const std::vector<std::string>& files, const std::string& start_file) {
  TargetMaps maps;
  maps.end = seg::read_labels(files.back());
  maps.end_file = files.back();
  for (std::size_t m = 0; m + 1 < files.size(); ++m) {
    maps.via.push_back(seg::resample_nearest(seg::read_labels(files[m]), maps.end.grid));
    maps.via_files.push_back(files[m]);
  }
  if (!start_file.empty()) {
    maps.start = seg::read_labels(start_file);
    maps.start_file = start_file;
  }
  return maps;
}

nlohmann::json carry_alignment(const std::vector<LabelMap>& maps, const std::string& file, solver::TargetSurfaces& targets,
                               const std::function<void(const std::string&)>& info) {
  nlohmann::json record = nlohmann::json::object();
  for (auto l : targets.labels) {
    auto it = std::find_if(maps.begin(), maps.end(), [l](const LabelMap& m) { return m.label == l; });
    if (it == maps.end()) throw InputError(file + ": has no map for label " + std::to_string(l) + ", which the target surfaces pull");
    solver::TargetSurfaces::Affine a;
    a.A = it->map.A;
    a.t = it->map.t;
    a.centre = it->map.centre;
    targets.alignment.push_back(a);
    const auto pr = seg::decompose(it->map);
    record[label_key(l)] = {
        {"translation_mm", a.t}, {"rotation_deg", pr.rotation_deg}, {"stretches", pr.stretches}, {"volume_ratio", pr.volume_ratio}};
    info("alignment: label " + std::to_string(l) + " translation (" + format_number(a.t[0]) + ", " + format_number(a.t[1]) + ", " +
         format_number(a.t[2]) + ") mm, rotation " + format_number(pr.rotation_deg) + " deg, volume x" + format_number(pr.volume_ratio, 4));
  }
  return record;
}

}  // namespace lungmps
