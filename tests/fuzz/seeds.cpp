// A small valid seed corpus for every fuzz target (make fuzz starts from it; unit_fuzz_tests checks
// that every seed is accepted, so the entries really reach the readers' success paths).
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fuzz_entries.hpp"
#include "particles/config.hpp"
#include "particles/vtu_io.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/segment_lungs.hpp"

namespace lungmps::fuzz {

namespace fs = std::filesystem;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), {});
}

}  // namespace

int write_seeds(const std::string& dir_s) {
  const fs::path dir(dir_s);
  int n = 0;
  auto put = [&](const std::string& target, const std::string& name, const std::string& bytes) {
    fs::create_directories(dir / target);
    std::ofstream(dir / target / name, std::ios::binary) << bytes;
    ++n;
  };
  const fs::path tmp = dir / ".tmp";
  fs::create_directories(tmp);

  // scene_json: the shipped scenes and one with every load, constraint and output key.
  for (const auto& e : fs::directory_iterator(fs::path(LUNGMPS_SOURCE_DIR_DEFAULT) / "pipeline/scenes"))
    if (e.path().extension() == ".json") put("scene_json", e.path().filename().string(), slurp(e.path()));
  const nlohmann::json mat = {
      {"labels", {1, 2}}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.45}, {"density_kg_m3", 960}, {"viscosity_m2_s", 0.013}};
  const nlohmann::json every = {
      {"schema_version", 1},
      {"formulation", {{"type", "tl_corrected"}, {"stress_model", "neo_hookean"}, {"hourglass_alpha", 0.1}}},
      {"integrator", {{"type", "velocity_verlet"}, {"safety", 0.5}}},
      {"time", {{"end_s", 0.5}}},
      {"materials", {{"lung", mat}}},
      {"loads", nlohmann::json::array({{{"type", "surface_radial"}, {"traction_pa", 5}, {"profile", "linear"}, {"ramp_s", 0.4}},
                                       {{"type", "body_force"}, {"acceleration_m_s2", {0, 0, -9.81}}},
                                       {{"type", "bottom_pressure"}, {"pressure_pa", 50}, {"labels", {1}}}})},
      {"constraints", nlohmann::json::array(
                          {{{"type", "rib_cage"}, {"lr_mm", 2}, {"ap_mm", 4}}, {{"type", "fixed"}, {"components", "z"}, {"top_mm", 5}}})},
      {"output", {{"frame_interval_s", 0.1}, {"marker_interval_s", 0.01}, {"checkpoint_every_steps", 100}}},
      {"stability", {{"max_stretch", 3}, {"min_stretch", 0.3}}}};
  put("scene_json", "every_key.json", every.dump(2));

  // params_json: an empty file of parameters and the full effective set with a comment.
  put("params_json", "empty.json", "{}");
  {
    ConfigReader r(nlohmann::json::object(), "defaults");
    (void)seg::read_segment_params(r);
    put("params_json", "defaults.json", "// every key at its default\n" + r.effective().dump(2));
  }

  // vtu: a particle file with a marker, and a frame-like file with arrays of several types.
  {
    auto ps = lattice_block(3, 3, 2, 5.0);
    Marker m;
    m.name = "M1";
    m.position_mm = {5, 5, 2.5};
    m.particles = {4, 13};
    m.weights = {0.5, 0.5};
    ps.markers.push_back(m);
    write_particles_vtu((tmp / "p.vtu").string(), ps);
    put("vtu", "particles.vtu", slurp(tmp / "p.vtu"));
    std::vector<double> x = {0, 1, 2}, y = {0, 0, 1}, z = {1, 2, 3};
    write_points_vtu((tmp / "f.vtu").string(), x, y, z,
                     {VtuArray{"displacement_mm", 3, std::vector<double>(9, 0.5), {}, {}, {}},
                      VtuArray{"pressure_pa", 1, {}, std::vector<float>(3, 1.f), {}, {}},
                      VtuArray{"label", 1, {}, {}, std::vector<std::uint8_t>(3, 1), {}}},
                     {{"TimeValue", 0.1}});
    put("vtu", "frame.vtu", slurp(tmp / "f.vtu"));
  }

  // csv: points, point pairs (named and bare), marker series.
  put("csv", "points.csv", "name,x_mm,y_mm,z_mm\n# a comment\nS1,1.5,-2,30\nS2,0,0,0\n");
  put("csv", "pairs.csv", "name,x0,y0,z0,x1,y1,z1\np1,1,2,3,1.5,2,1\n");
  put("csv", "pairs_bare.csv", "1,2,3,4,5,6\n7,8,9,10,11,12\n");
  put("csv", "trajectory.csv", "time_s,marker,dx_mm,dy_mm,dz_mm\n0,M1,0,0,0\n0.1,M1,0.1,0.2,-1\n");
  put("csv", "markers.csv", "time_s,marker,x_mm,y_mm,z_mm,dx_mm,dy_mm,dz_mm\n0,M1,1,2,3,0,0,0\n0.1,M1,1,2,2,0,0,-1\n");

  // image: a tiny CT in each format, prefixed by the byte that picks the format.
  {
    ImageGrid g;
    g.size = {6, 5, 4};
    g.spacing = {2, 2, 3};
    g.origin = {-5, -4, -6};
    CtVolume ct(g);
    for (std::size_t i = 0; i < ct.data.size(); ++i) ct.data[i] = std::int16_t(i % 3 == 0 ? -1000 : 40 + int(i));
    const char* exts[] = {".nii", ".nii.gz", ".mha", ".nrrd"};
    for (int k = 0; k < 4; ++k) {
      const fs::path p = tmp / (std::string("ct") + exts[k]);
      seg::write_ct(p.string(), ct);
      put("image", std::string("ct") + exts[k], std::string(1, char(k)) + slurp(p));
    }
  }
  fs::remove_all(tmp);
  return n;
}

}  // namespace lungmps::fuzz
