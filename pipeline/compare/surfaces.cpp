#include "pipeline/compare/surfaces.hpp"

#include <vtkCellArray.h>
#include <vtkDiscreteFlyingEdges3D.h>
#include <vtkDoubleArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkTriangleFilter.h>
#include <vtkWindowedSincPolyDataFilter.h>
#include <vtkXMLPolyDataWriter.h>

#include "particles/error.hpp"

namespace lungmps {

Surface label_surface(const LabelVolume& labels, std::uint8_t l, int iters) {
  const auto& g = labels.grid;
  // Index space (origin 0, spacing 1), one voxel of background padding; points are mapped to
  // the patient frame afterwards with the grid's own index-to-physical transform (direction kept).
  vtkNew<vtkImageData> img;
  img->SetDimensions(int(g.size[0]) + 2, int(g.size[1]) + 2, int(g.size[2]) + 2);
  img->AllocateScalars(VTK_UNSIGNED_CHAR, 1);
  auto* p = static_cast<unsigned char*>(img->GetScalarPointer());
  std::fill(p, p + (g.size[0] + 2) * (g.size[1] + 2) * (g.size[2] + 2), 0);
  std::size_t count = 0;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i)
        if (labels.at(i, j, k) == l) {
          p[(i + 1) + (g.size[0] + 2) * ((j + 1) + (g.size[1] + 2) * (k + 1))] = 1;
          ++count;
        }
  Surface s;
  if (!count) return s;
  vtkNew<vtkDiscreteFlyingEdges3D> fe;
  fe->SetInputData(img);
  fe->SetValue(0, 1);
  vtkNew<vtkWindowedSincPolyDataFilter> sm;
  sm->SetInputConnection(fe->GetOutputPort());
  sm->SetNumberOfIterations(iters);
  sm->SetPassBand(0.1);
  sm->NormalizeCoordinatesOn();
  vtkNew<vtkTriangleFilter> tri;
  tri->SetInputConnection(sm->GetOutputPort());
  tri->Update();
  auto* out = tri->GetOutput();
  for (vtkIdType q = 0; q < out->GetNumberOfPoints(); ++q) {
    double a[3];
    out->GetPoint(q, a);
    const auto w = g.to_physical(a[0] - 1, a[1] - 1, a[2] - 1);
    s.x.push_back(w[0]);
    s.y.push_back(w[1]);
    s.z.push_back(w[2]);
  }
  auto* polys = out->GetPolys();
  polys->InitTraversal();
  vtkNew<vtkIdList> ids;
  while (polys->GetNextCell(ids))
    if (ids->GetNumberOfIds() == 3)
      for (int c = 0; c < 3; ++c) s.triangles.push_back(ids->GetId(c));
  return s;
}

void write_surface_vtp(const std::string& path, const Surface& s) {
  vtkNew<vtkPolyData> pd;
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  for (std::size_t i = 0; i < s.x.size(); ++i) pts->InsertNextPoint(s.x[i], s.y[i], s.z[i]);
  pd->SetPoints(pts);
  vtkNew<vtkCellArray> cells;
  for (std::size_t t = 0; t + 2 < s.triangles.size(); t += 3) {
    const vtkIdType tri[3] = {s.triangles[t], s.triangles[t + 1], s.triangles[t + 2]};
    cells->InsertNextCell(3, tri);
  }
  pd->SetPolys(cells);
  for (const auto& [name, v] : s.arrays) {
    vtkNew<vtkDoubleArray> a;
    a->SetName(name.c_str());
    for (double x : v) a->InsertNextValue(x);
    pd->GetPointData()->AddArray(a);
  }
  vtkNew<vtkXMLPolyDataWriter> w;
  w->SetFileName(path.c_str());
  w->SetInputData(pd);
  w->SetDataModeToAppended();
  w->EncodeAppendedDataOff();
  w->SetCompressorTypeToZLib();
  if (w->Write() != 1) throw InputError(path + ": cannot write the surface");
}

}  // namespace lungmps
