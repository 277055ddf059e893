#include "particles/vtu_io.hpp"

#include <vtkCellArray.h>
#include <vtkCellType.h>
#include <vtkDoubleArray.h>
#include <vtkFieldData.h>
#include <vtkFloatArray.h>
#include <vtkIdTypeArray.h>
#include <vtkInformation.h>
#include <vtkInformationVector.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkSmartPointer.h>
#include <vtkStringArray.h>
#include <vtkTypeInt64Array.h>
#include <vtkUnsignedCharArray.h>
#include <vtkUnstructuredGrid.h>
#include <vtkXMLUnstructuredGridReader.h>
#include <vtkXMLUnstructuredGridWriter.h>

#include <cmath>
#include <filesystem>

#include "particles/error.hpp"
#include "particles/stderr_capture.hpp"
#include "particles/vtk_xml_check.hpp"

namespace lungmps {

namespace {

vtkSmartPointer<vtkUnstructuredGrid> make_grid(const std::vector<double>& x, const std::vector<double>& y, const std::vector<double>& z) {
  const vtkIdType n = vtkIdType(x.size());
  auto grid = vtkSmartPointer<vtkUnstructuredGrid>::New();
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  pts->SetNumberOfPoints(n);
  for (vtkIdType i = 0; i < n; ++i) pts->SetPoint(i, x[std::size_t(i)], y[std::size_t(i)], z[std::size_t(i)]);
  grid->SetPoints(pts);
  vtkNew<vtkIdTypeArray> conn;
  conn->SetNumberOfValues(n);
  vtkNew<vtkIdTypeArray> offs;
  offs->SetNumberOfValues(n + 1);
  for (vtkIdType i = 0; i < n; ++i) {
    conn->SetValue(i, i);
    offs->SetValue(i, i);
  }
  offs->SetValue(n, n);
  vtkNew<vtkCellArray> cells;
  cells->SetData(offs, conn);
  grid->SetCells(VTK_VERTEX, cells);
  return grid;
}

template <typename VtkArray, typename T>
vtkSmartPointer<vtkDataArray> make_array(const std::vector<T>& v, int components) {
  auto d = vtkSmartPointer<VtkArray>::New();
  d->SetNumberOfComponents(components);
  d->SetNumberOfTuples(vtkIdType(v.size()) / components);
  for (std::size_t i = 0; i < v.size(); ++i) d->SetValue(vtkIdType(i), v[i]);
  return d;
}

void add_array(vtkDataSetAttributes* pd, const VtuArray& a) {
  vtkSmartPointer<vtkDataArray> arr;
  if (!a.f64.empty()) arr = make_array<vtkDoubleArray>(a.f64, a.components);
  else if (!a.f32.empty()) arr = make_array<vtkFloatArray>(a.f32, a.components);
  else if (!a.u8.empty()) arr = make_array<vtkUnsignedCharArray>(a.u8, a.components);
  else arr = make_array<vtkTypeInt64Array>(a.i64, a.components);
  arr->SetName(a.name.c_str());
  pd->AddArray(arr);
}

void write_grid(const std::string& path, vtkUnstructuredGrid* grid) {
  vtkNew<vtkXMLUnstructuredGridWriter> w;
  w->SetFileName(path.c_str());
  w->SetInputData(grid);
  w->SetDataModeToAppended();
  w->EncodeAppendedDataOff();
  w->SetCompressorTypeToZLib();
  if (w->Write() != 1) throw InputError(path + ": cannot write the .vtu file");
}

vtkSmartPointer<vtkUnstructuredGrid> read_grid(const std::string& path) {
  if (!std::filesystem::exists(path)) throw InputError(path + ": no such file");
  check_vtk_xml_file(path);
  StderrCapture quiet;  // VTK's parser logs its errors on stderr; a stage's error is one line
  vtkNew<vtkXMLUnstructuredGridReader> r;
  if (!r->CanReadFile(path.c_str())) throw InputError(path + ": not a VTK XML unstructured grid (.vtu) file");
  r->SetFileName(path.c_str());
  r->Update();
  const std::string said = quiet.release();
  if (r->GetErrorCode() != 0 || said.find("ERR|") != std::string::npos || said.find("rror") != std::string::npos)
    throw InputError(path + ": cannot read the .vtu file (truncated or corrupt?)");
  auto g = vtkSmartPointer<vtkUnstructuredGrid>(r->GetOutput());
  if (!g || !g->GetPoints()) throw InputError(path + ": the .vtu file has no points");
  return g;
}

vtkDataArray* need(vtkUnstructuredGrid* g, const std::string& path, const char* name, int comps) {
  auto* a = g->GetPointData()->GetArray(name);
  if (!a) throw InputError(path + ": point array '" + name + "' is missing");
  if (a->GetNumberOfComponents() != comps)
    throw InputError(path + ": point array '" + name + "' has " + std::to_string(a->GetNumberOfComponents()) + " components, expected " +
                     std::to_string(comps));
  if (a->GetNumberOfTuples() != g->GetNumberOfPoints())
    throw InputError(path + ": point array '" + name + "' has " + std::to_string(a->GetNumberOfTuples()) + " values for " +
                     std::to_string(g->GetNumberOfPoints()) + " points");
  return a;
}

}  // namespace

void write_points_vtu(const std::string& path, const std::vector<double>& x, const std::vector<double>& y, const std::vector<double>& z,
                      const std::vector<VtuArray>& arrays, const std::map<std::string, double>& field) {
  auto grid = make_grid(x, y, z);
  for (const auto& a : arrays) add_array(grid->GetPointData(), a);
  for (const auto& [k, v] : field) {
    vtkNew<vtkDoubleArray> d;
    d->SetName(k.c_str());
    d->InsertNextValue(v);
    grid->GetFieldData()->AddArray(d);
  }
  write_grid(path, grid);
}

void write_particles_vtu(const std::string& path, const ParticleSet& ps) {
  const std::size_t n = ps.size();
  std::vector<VtuArray> arrays(6);
  arrays[0].name = "id";
  arrays[0].i64 = ps.id;
  arrays[1].name = "label";
  arrays[1].u8 = ps.label;
  arrays[2].name = "volume_mm3";
  arrays[2].f64 = ps.volume_mm3;
  arrays[3].name = "surface";
  arrays[3].u8 = ps.surface;
  arrays[4].name = "normal";
  arrays[4].components = 3;
  arrays[4].f32.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    arrays[4].f32[3 * i] = ps.nx[i];
    arrays[4].f32[3 * i + 1] = ps.ny[i];
    arrays[4].f32[3 * i + 2] = ps.nz[i];
  }
  arrays[5].name = "depth_mm";
  arrays[5].f32 = ps.depth_mm;
  if (!ps.hu.empty()) {
    arrays.emplace_back();
    arrays.back().name = "hu";
    arrays.back().f32 = ps.hu;
  }
  auto grid = make_grid(ps.x, ps.y, ps.z);
  if (n == 0) throw InputError(path + ": refusing to write an empty particle set");
  for (const auto& a : arrays) add_array(grid->GetPointData(), a);
  auto* fd = grid->GetFieldData();
  {
    vtkNew<vtkDoubleArray> d;
    d->SetName("spacing_mm");
    d->InsertNextValue(ps.spacing_mm);
    fd->AddArray(d);
    vtkNew<vtkDoubleArray> ax;
    ax->SetName("lattice_axes");
    for (double v : ps.lattice_axes) ax->InsertNextValue(v);
    fd->AddArray(ax);
    vtkNew<vtkDoubleArray> sup;
    sup->SetName("superior_z");
    sup->InsertNextValue(ps.superior_z);
    fd->AddArray(sup);
    vtkNew<vtkDoubleArray> sv;
    sv->SetName("lungmps_schema_version");
    sv->InsertNextValue(1);
    fd->AddArray(sv);
  }
  if (!ps.markers.empty()) {
    vtkNew<vtkStringArray> names;
    names->SetName("marker_name");
    vtkNew<vtkDoubleArray> pos;
    pos->SetName("marker_position_mm");
    pos->SetNumberOfComponents(3);
    vtkNew<vtkTypeInt64Array> offs, parts;
    offs->SetName("marker_offsets");
    parts->SetName("marker_particle");
    vtkNew<vtkDoubleArray> w;
    w->SetName("marker_weight");
    offs->InsertNextValue(0);
    for (const auto& m : ps.markers) {
      names->InsertNextValue(m.name);
      pos->InsertNextTuple3(m.position_mm[0], m.position_mm[1], m.position_mm[2]);
      for (std::size_t k = 0; k < m.particles.size(); ++k) {
        parts->InsertNextValue(m.particles[k]);
        w->InsertNextValue(m.weights[k]);
      }
      offs->InsertNextValue(parts->GetNumberOfValues());
    }
    fd->AddArray(names);
    fd->AddArray(pos);
    fd->AddArray(offs);
    fd->AddArray(parts);
    fd->AddArray(w);
  }
  write_grid(path, grid);
}

ParticleSet read_particles_vtu(const std::string& path) {
  auto g = read_grid(path);
  const vtkIdType n = g->GetNumberOfPoints();
  ParticleSet ps;
  ps.resize(std::size_t(n));
  auto* id = need(g, path, "id", 1);
  auto* label = need(g, path, "label", 1);
  auto* vol = need(g, path, "volume_mm3", 1);
  auto* surf = need(g, path, "surface", 1);
  auto* nrm = need(g, path, "normal", 3);
  auto* depth = need(g, path, "depth_mm", 1);
  for (vtkIdType i = 0; i < n; ++i) {
    double p[3];
    g->GetPoint(i, p);
    const std::size_t k = std::size_t(i);
    ps.x[k] = p[0];
    ps.y[k] = p[1];
    ps.z[k] = p[2];
    ps.id[k] = std::int64_t(id->GetTuple1(i));
    const double l = label->GetTuple1(i);
    if (!(l >= 0 && l <= 255 && l == std::floor(l))) throw InputError(path + ": point array 'label' holds " + std::to_string(l));
    ps.label[k] = std::uint8_t(l);
    ps.volume_mm3[k] = vol->GetTuple1(i);
    const double sf = surf->GetTuple1(i);
    if (!(sf == 0 || sf == 1 || sf == kOpenSurface))
      throw InputError(path + ": point array 'surface' holds " + std::to_string(sf) + " (0 inside, 1 surface, 2 open)");
    ps.surface[k] = std::uint8_t(sf);
    const double* v = nrm->GetTuple3(i);
    ps.nx[k] = float(v[0]);
    ps.ny[k] = float(v[1]);
    ps.nz[k] = float(v[2]);
    ps.depth_mm[k] = float(depth->GetTuple1(i));
  }
  if (auto* hu = g->GetPointData()->GetArray("hu")) {
    if (hu->GetNumberOfComponents() != 1 || hu->GetNumberOfTuples() != n)
      throw InputError(path + ": point array 'hu' must have one component per point");
    ps.hu.resize(std::size_t(n));
    for (vtkIdType i = 0; i < n; ++i) ps.hu[std::size_t(i)] = float(hu->GetTuple1(i));
  }
  auto* fd = g->GetFieldData();
  if (auto* s = fd->GetArray("spacing_mm"); s && s->GetNumberOfTuples() >= 1 && s->GetNumberOfComponents() == 1)
    ps.spacing_mm = s->GetTuple1(0);
  if (!(ps.spacing_mm > 0) || !std::isfinite(ps.spacing_mm)) throw InputError(path + ": field 'spacing_mm' is missing or not positive");
  if (auto* ax = fd->GetArray("lattice_axes"); ax && ax->GetNumberOfTuples() == 9 && ax->GetNumberOfComponents() == 1)
    for (int a = 0; a < 9; ++a) ps.lattice_axes[std::size_t(a)] = ax->GetTuple1(a);
  if (auto* sup = fd->GetArray("superior_z"); sup && sup->GetNumberOfTuples() >= 1 && sup->GetNumberOfComponents() == 1) {
    ps.superior_z = sup->GetTuple1(0);
    if (ps.superior_z != 1 && ps.superior_z != -1) throw InputError(path + ": field 'superior_z' must be 1 or -1");
  }
  auto* names = vtkStringArray::SafeDownCast(fd->GetAbstractArray("marker_name"));
  if (names) {
    // Every size and index checked before use: the field arrays come from the user's file.
    auto* pos = fd->GetArray("marker_position_mm");
    auto* offs = fd->GetArray("marker_offsets");
    auto* parts = fd->GetArray("marker_particle");
    auto* w = fd->GetArray("marker_weight");
    const vtkIdType nm = names->GetNumberOfValues();
    if (!pos || !offs || !parts || !w || offs->GetNumberOfTuples() != nm + 1 || pos->GetNumberOfComponents() != 3 ||
        pos->GetNumberOfTuples() != nm || offs->GetNumberOfComponents() != 1 || parts->GetNumberOfComponents() != 1 ||
        w->GetNumberOfComponents() != 1 || parts->GetNumberOfTuples() != w->GetNumberOfTuples())
      throw InputError(path + ": marker field arrays are incomplete or of the wrong shape");
    const double npairs = double(parts->GetNumberOfTuples());
    for (vtkIdType m = 0; m < nm; ++m) {
      Marker mk;
      mk.name = names->GetValue(m);
      const double a0 = offs->GetTuple1(m), a1 = offs->GetTuple1(m + 1);
      if (!(a0 >= 0 && a1 >= a0 && a1 <= npairs)) throw InputError(path + ": marker " + mk.name + " has invalid offsets");
      const double* p = pos->GetTuple3(m);
      mk.position_mm = {p[0], p[1], p[2]};
      for (auto k = vtkIdType(a0); k < vtkIdType(a1); ++k) {
        const double pi = parts->GetTuple1(k), wk = w->GetTuple1(k);
        if (!(pi >= 0 && pi < double(n))) throw InputError(path + ": marker " + mk.name + " refers to a particle out of range");
        if (!std::isfinite(wk)) throw InputError(path + ": marker " + mk.name + " has a non-finite weight");
        mk.particles.push_back(std::uint32_t(pi));
        mk.weights.push_back(wk);
      }
      if (!std::isfinite(p[0] + p[1] + p[2])) throw InputError(path + ": marker " + mk.name + " has a non-finite position");
      ps.markers.push_back(std::move(mk));
    }
  }
  ps.validate(path);
  return ps;
}

VtuData read_points_vtu(const std::string& path) {
  auto g = read_grid(path);
  VtuData d;
  const vtkIdType n = g->GetNumberOfPoints();
  d.x.resize(std::size_t(n));
  d.y.resize(std::size_t(n));
  d.z.resize(std::size_t(n));
  for (vtkIdType i = 0; i < n; ++i) {
    double p[3];
    g->GetPoint(i, p);
    d.x[std::size_t(i)] = p[0];
    d.y[std::size_t(i)] = p[1];
    d.z[std::size_t(i)] = p[2];
  }
  auto* pd = g->GetPointData();
  for (int a = 0; a < pd->GetNumberOfArrays(); ++a) {
    auto* arr = pd->GetArray(a);
    if (!arr || !arr->GetName()) continue;
    if (arr->GetNumberOfTuples() != n)
      throw InputError(path + ": point array '" + arr->GetName() + "' has " + std::to_string(arr->GetNumberOfTuples()) + " values for " +
                       std::to_string(n) + " points");
    const int c = arr->GetNumberOfComponents();
    std::vector<double> v(std::size_t(n) * std::size_t(c));
    for (vtkIdType i = 0; i < n; ++i)
      for (int k = 0; k < c; ++k) v[std::size_t(i) * std::size_t(c) + std::size_t(k)] = arr->GetComponent(i, k);
    d.arrays[arr->GetName()] = std::move(v);
    d.components[arr->GetName()] = c;
  }
  auto* fd = g->GetFieldData();
  for (int a = 0; a < fd->GetNumberOfArrays(); ++a) {
    auto* arr = fd->GetArray(a);
    if (arr && arr->GetName() && arr->GetNumberOfTuples() >= 1) d.field[arr->GetName()] = arr->GetComponent(0, 0);
  }
  return d;
}

}  // namespace lungmps
