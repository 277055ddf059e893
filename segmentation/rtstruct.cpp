// DICOM RT Structure Set in (segmentation/rtstruct.hpp): the ROIs and their contours read with
// GDCM, one chosen by name, rasterised on a CT's grid. Writing is in rtstruct_write.cpp.
#include "segmentation/rtstruct.hpp"

#include <gdcmDirectory.h>
#include <gdcmReader.h>
#include <gdcmScanner.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <ctime>
#include <map>
#include <sstream>

#include "particles/error.hpp"
#include "segmentation/dicom_util.hpp"

namespace lungmps::seg {

using namespace dicom_detail;

RtStructureSet read_rtstruct(const std::string& path) {
  gdcm::Reader r;
  r.SetFileName(path.c_str());
  if (!r.Read()) throw InputError(path + ": not a DICOM file (GDCM cannot read it)");
  const gdcm::DataSet& ds = r.GetFile().GetDataSet();
  const std::string modality = value(ds, 0x0008, 0x0060);
  if (modality != "RTSTRUCT") throw InputError(path + ": modality is '" + modality + "', not RTSTRUCT");
  RtStructureSet rs;
  for (const auto* f : items(ds, 0x3006, 0x0010)) {
    rs.frame_of_reference_uid = value(*f, 0x0020, 0x0052);
    if (!rs.frame_of_reference_uid.empty()) break;
  }
  for (const auto* roi : items(ds, 0x3006, 0x0020)) {
    RtRoi x;
    x.number = std::atoi(value(*roi, 0x3006, 0x0022).c_str());
    x.name = value(*roi, 0x3006, 0x0026);
    x.frame_of_reference_uid = value(*roi, 0x3006, 0x0024);
    if (x.frame_of_reference_uid.empty()) x.frame_of_reference_uid = rs.frame_of_reference_uid;
    rs.rois.push_back(x);
  }
  if (rs.rois.empty()) throw InputError(path + ": the structure set has no ROI (Structure Set ROI Sequence 3006,0020)");
  for (const auto* rc : items(ds, 0x3006, 0x0039)) {
    const int number = std::atoi(value(*rc, 0x3006, 0x0084).c_str());
    auto it = std::find_if(rs.rois.begin(), rs.rois.end(), [&](const RtRoi& x) { return x.number == number; });
    if (it == rs.rois.end()) continue;
    for (const auto* c : items(*rc, 0x3006, 0x0040)) {
      const std::string type = value(*c, 0x3006, 0x0042);
      if (!type.empty() && type != "CLOSED_PLANAR") continue;  // points and open polylines bound no region
      std::string data = value(*c, 0x3006, 0x0050);
      std::replace(data.begin(), data.end(), '\\', ' ');
      std::istringstream is(data);
      std::vector<double> v;
      for (double d; is >> d;) v.push_back(d);
      if (v.size() % 3 != 0 || v.size() < 9)
        throw InputError(path + ": ROI '" + it->name + "': a contour has " + std::to_string(v.size()) +
                         " coordinates (3 per point, at least 3 points)");
      std::vector<Vec3d> poly;
      for (std::size_t k = 0; k < v.size(); k += 3) {
        if (!std::isfinite(v[k]) || !std::isfinite(v[k + 1]) || !std::isfinite(v[k + 2]))
          throw InputError(path + ": ROI '" + it->name + "': a contour point is not finite");
        poly.push_back({v[k], v[k + 1], v[k + 2]});
      }
      it->contours.push_back(std::move(poly));
    }
  }
  return rs;
}

const RtRoi& select_roi(const RtStructureSet& rs, const std::string& name, const std::string& path) {
  std::string names;
  for (const auto& r : rs.rois) names += (names.empty() ? "" : ", ") + ("'" + r.name + "'");
  if (!name.empty()) {
    for (const auto& r : rs.rois)
      if (lower(r.name) == lower(name)) return r;
    throw InputError(path + ": no ROI named '" + name + "' (ROIs: " + names + ")");
  }
  if (rs.rois.size() == 1) return rs.rois.front();
  const RtRoi* gtv = nullptr;
  int n = 0;
  for (const auto& r : rs.rois)
    if (lower(r.name).find("gtv") != std::string::npos) {
      gtv = &r;
      ++n;
    }
  if (n == 1) return *gtv;
  throw InputError(path + ": holds " + std::to_string(rs.rois.size()) + " ROIs; pick the tumor with --roi NAME (ROIs: " + names + ")");
}

LabelVolume rasterize_roi(const RtRoi& roi, const ImageGrid& g) {
  if (roi.contours.empty()) throw InputError("ROI '" + roi.name + "' has no closed planar contour");
  LabelVolume out(g);
  // Per slice, the even-odd parity of each voxel centre over all the ROI's contours on that slice.
  const std::size_t plane = g.size[0] * g.size[1];
  std::vector<std::uint8_t> parity(plane);
  std::vector<std::vector<std::size_t>> by_slice(g.size[2]);  // contour indices per slice
  std::vector<std::vector<std::array<double, 2>>> index_poly(roi.contours.size());
  for (std::size_t c = 0; c < roi.contours.size(); ++c) {
    double kmin = 1e300, kmax = -1e300;
    for (const auto& p : roi.contours[c]) {
      const auto idx = g.to_index(p);
      index_poly[c].push_back({idx[0], idx[1]});
      kmin = std::min(kmin, idx[2]);
      kmax = std::max(kmax, idx[2]);
    }
    if (kmax - kmin > 0.6 || std::fabs(kmin - std::round(kmin)) > 0.3)
      throw InputError("ROI '" + roi.name + "': a contour spans slice indices " + std::to_string(kmin) + " to " + std::to_string(kmax) +
                       " of the CT: it does not lie in one of its slices (another frame, or a non-axial contour)");
    const long k = std::lround(kmin);
    if (k < 0 || k >= long(g.size[2])) continue;  // outside the CT's slices
    by_slice[std::size_t(k)].push_back(c);
  }
  for (std::size_t k = 0; k < g.size[2]; ++k) {
    if (by_slice[k].empty()) continue;
    std::fill(parity.begin(), parity.end(), 0);
    for (const auto c : by_slice[k]) {
      const auto& ip = index_poly[c];
      double ilo = 1e300, ihi = -1e300, jlo = 1e300, jhi = -1e300;
      for (const auto& q : ip) {
        ilo = std::min(ilo, q[0]);
        ihi = std::max(ihi, q[0]);
        jlo = std::min(jlo, q[1]);
        jhi = std::max(jhi, q[1]);
      }
      const long i0 = std::max(0L, long(std::ceil(ilo))), i1 = std::min(long(g.size[0]) - 1, long(std::floor(ihi)));
      const long j0 = std::max(0L, long(std::ceil(jlo))), j1 = std::min(long(g.size[1]) - 1, long(std::floor(jhi)));
      for (long j = j0; j <= j1; ++j) {
        // Crossings of the row j with the polygon's edges, then every centre between pairs.
        std::vector<double> xs;
        for (std::size_t e = 0; e < ip.size(); ++e) {
          const auto& a = ip[e];
          const auto& b = ip[(e + 1) % ip.size()];
          if ((a[1] > double(j)) != (b[1] > double(j))) xs.push_back(a[0] + (double(j) - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
        }
        std::sort(xs.begin(), xs.end());
        for (std::size_t q = 0; q + 1 < xs.size(); q += 2)
          for (long i = std::max(i0, long(std::ceil(xs[q]))); i <= std::min(i1, long(std::floor(xs[q + 1]))); ++i)
            parity[std::size_t(i) + g.size[0] * std::size_t(j)] ^= 1;
      }
    }
    for (std::size_t q = 0; q < plane; ++q) out.data[q + plane * k] = parity[q];
  }
  return out;
}

}  // namespace lungmps::seg
