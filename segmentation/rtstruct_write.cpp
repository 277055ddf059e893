// DICOM RT Structure Set out (segmentation/rtstruct.hpp): the series a structure set refers to,
// a label's contours slice by slice, and the RTSTRUCT file written with GDCM.
#include <gdcmDirectory.h>
#include <gdcmReader.h>
#include <gdcmScanner.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include "particles/error.hpp"
#include "segmentation/dicom_util.hpp"
#include "segmentation/rtstruct.hpp"

namespace lungmps::seg {

using namespace dicom_detail;

namespace {

std::vector<double> numbers(const std::string& text) {
  std::string t = text;
  std::replace(t.begin(), t.end(), '\\', ' ');
  std::istringstream is(t);
  std::vector<double> v;
  for (double d; is >> d;) v.push_back(d);
  return v;
}

// A string element, padded to even length (UIDs with a NUL, text with a space).
void put(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, const gdcm::VR& vr, std::string text) {
  if (text.size() % 2) text += vr == gdcm::VR::UI ? '\0' : ' ';
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(vr);
  de.SetByteValue(text.data(), std::uint32_t(text.size()));
  ds.Replace(de);
}

// A sequence element of `items` data sets.
void put_sequence(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, const std::vector<gdcm::DataSet>& items) {
  gdcm::SmartPointer<gdcm::SequenceOfItems> sq = new gdcm::SequenceOfItems;
  sq->SetLengthToUndefined();
  for (const auto& nested : items) {
    gdcm::Item it;
    it.SetVLToUndefined();
    it.SetNestedDataSet(nested);
    sq->AddItem(it);
  }
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(gdcm::VR::SQ);
  de.SetValue(*sq);
  de.SetVLToUndefined();
  ds.Replace(de);
}

std::string decimal(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", v);
  std::string s = b;
  if (s == "-0.000") s = "0.000";
  return s;
}

}  // namespace

DicomSeriesRef read_series_ref(const std::string& dir, const std::string& series_uid) {
  gdcm::Directory d;
  d.Load(dir.c_str(), true);
  const auto& files = d.GetFilenames();
  if (files.empty()) throw InputError(dir + ": holds no files (a DICOM series folder is needed for an RTSTRUCT)");
  const gdcm::Tag t_sop(0x0008, 0x0018), t_class(0x0008, 0x0016), t_series(0x0020, 0x000e), t_study(0x0020, 0x000d), t_for(0x0020, 0x0052),
      t_ipp(0x0020, 0x0032), t_iop(0x0020, 0x0037);
  gdcm::Scanner sc;
  for (const auto& t : {t_sop, t_class, t_series, t_study, t_for, t_ipp, t_iop}) sc.AddTag(t);
  if (!sc.Scan(files)) throw InputError(dir + ": the DICOM files cannot be scanned");
  std::map<std::string, std::vector<std::string>> by_series;
  for (const auto& f : files) {
    const char* s = sc.GetValue(f.c_str(), t_series);
    const char* c = sc.GetValue(f.c_str(), t_sop);
    if (s && c && sc.GetValue(f.c_str(), t_ipp)) by_series[s].push_back(f);
  }
  auto trim = [](std::string s) {
    while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
    return s;
  };
  std::map<std::string, std::vector<std::string>> series;
  for (auto& [k, v] : by_series) series[trim(k)] = v;
  if (series.empty()) throw InputError(dir + ": holds no DICOM image slices (SOP Instance UID and Image Position Patient)");
  std::string uid = series_uid;
  if (uid.empty()) {
    if (series.size() > 1)
      throw InputError(dir + ": holds " + std::to_string(series.size()) + " series; the RTSTRUCT needs the one the CT was read from");
    uid = series.begin()->first;
  }
  auto it = series.find(uid);
  if (it == series.end()) {
    // ITK's series identifier may carry more than the UID (GDCMSeriesFileNames appends the slice
    // size): the one series whose UID begins it.
    for (auto s = series.begin(); s != series.end(); ++s)
      if (uid.rfind(s->first, 0) == 0 && (it == series.end() || s->first.size() > it->first.size())) it = s;
  }
  if (it == series.end()) throw InputError(dir + ": holds no series " + uid);
  uid = it->first;
  DicomSeriesRef ref;
  ref.series_uid = uid;
  // The patient and study from the first slice.
  gdcm::Reader r;
  r.SetFileName(it->second.front().c_str());
  if (!r.Read()) throw InputError(it->second.front() + ": not a DICOM file (GDCM cannot read it)");
  const auto& ds = r.GetFile().GetDataSet();
  const struct {
    std::string* field;
    std::uint16_t group, element;
  } tags[] = {{&ref.study_uid, 0x0020, 0x000d},        {&ref.frame_of_reference_uid, 0x0020, 0x0052},
              {&ref.sop_class_uid, 0x0008, 0x0016},    {&ref.patient_name, 0x0010, 0x0010},
              {&ref.patient_id, 0x0010, 0x0020},       {&ref.patient_birth_date, 0x0010, 0x0030},
              {&ref.patient_sex, 0x0010, 0x0040},      {&ref.study_date, 0x0008, 0x0020},
              {&ref.study_time, 0x0008, 0x0030},       {&ref.study_id, 0x0020, 0x0010},
              {&ref.accession_number, 0x0008, 0x0050}, {&ref.referring_physician, 0x0008, 0x0090}};
  for (const auto& t : tags) *t.field = value(ds, t.group, t.element);
  if (ref.frame_of_reference_uid.empty()) throw InputError(dir + ": the series has no Frame of Reference UID (0020,0052)");
  const auto iop = numbers(value(ds, 0x0020, 0x0037));
  if (iop.size() == 6) {
    ref.normal = {iop[1] * iop[5] - iop[2] * iop[4], iop[2] * iop[3] - iop[0] * iop[5], iop[0] * iop[4] - iop[1] * iop[3]};
    const double n = std::sqrt(ref.normal[0] * ref.normal[0] + ref.normal[1] * ref.normal[1] + ref.normal[2] * ref.normal[2]);
    if (n > 0)
      for (auto& c : ref.normal) c /= n;
  }
  for (const auto& f : it->second) {
    const auto ipp = numbers(sc.GetValue(f.c_str(), t_ipp));
    if (ipp.size() != 3) throw InputError(f + ": Image Position Patient (0020,0032) is not 3 numbers");
    ref.slices.push_back({trim(sc.GetValue(f.c_str(), t_sop)), ipp[0] * ref.normal[0] + ipp[1] * ref.normal[1] + ipp[2] * ref.normal[2]});
  }
  std::sort(ref.slices.begin(), ref.slices.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  return ref;
}

std::vector<std::vector<Vec3d>> label_contours(const LabelVolume& v, std::uint8_t l) {
  std::vector<std::vector<Vec3d>> out;
  const auto& g = v.grid;
  const long nx = long(g.size[0]), ny = long(g.size[1]);
  auto in = [&](long i, long j, std::size_t k) {
    return i >= 0 && j >= 0 && i < nx && j < ny && v.at(std::size_t(i), std::size_t(j), k) == l;
  };
  // Corner (ci, cj) is the voxel corner at index (ci - 0.5, cj - 0.5); a directed edge runs with the
  // label's voxels on its left (counter-clockwise in index space).
  const long cx = nx + 1;
  for (std::size_t k = 0; k < g.size[2]; ++k) {
    std::multimap<long, long> next;  // corner -> corner
    for (long j = 0; j < ny; ++j)
      for (long i = 0; i < nx; ++i) {
        if (!in(i, j, k)) continue;
        const long c00 = i + cx * j, c10 = (i + 1) + cx * j, c11 = (i + 1) + cx * (j + 1), c01 = i + cx * (j + 1);
        if (!in(i, j - 1, k)) next.emplace(c00, c10);
        if (!in(i + 1, j, k)) next.emplace(c10, c11);
        if (!in(i, j + 1, k)) next.emplace(c11, c01);
        if (!in(i - 1, j, k)) next.emplace(c01, c00);
      }
    while (!next.empty()) {
      // Follow edges from the first until the loop closes; at a corner two loops touch (a diagonal
      // pair of voxels), either way round gives the same voxel centres inside.
      std::vector<long> loop;
      auto e = next.begin();
      const long first = e->first;
      long at = first;
      while (true) {
        const auto f = next.find(at);
        if (f == next.end()) break;
        loop.push_back(at);
        at = f->second;
        next.erase(f);
        if (at == first) break;
      }
      if (loop.size() < 4) continue;
      // Keep the corners where the direction turns.
      std::vector<Vec3d> poly;
      const std::size_t m = loop.size();
      for (std::size_t q = 0; q < m; ++q) {
        const long a = loop[(q + m - 1) % m], b = loop[q], c = loop[(q + 1) % m];
        const long d1x = b % cx - a % cx, d1y = b / cx - a / cx, d2x = c % cx - b % cx, d2y = c / cx - b / cx;
        if (d1x == d2x && d1y == d2y) continue;
        poly.push_back(g.to_physical(double(b % cx) - 0.5, double(b / cx) - 0.5, double(k)));
      }
      if (poly.size() >= 3) out.push_back(std::move(poly));
    }
  }
  return out;
}

void write_rtstruct(const std::string& path, const std::vector<RtRoi>& rois, const DicomSeriesRef& ref, const std::string& label,
                    const std::string& description) {
  if (ref.slices.empty()) throw InputError(path + ": the referenced series has no slices");
  const char* rtstruct_class = "1.2.840.10008.5.1.4.1.1.481.3";  // RT Structure Set Storage
  gdcm::UIDGenerator uid;
  const std::string sop_uid = uid.Generate(), series_uid = uid.Generate();
  char date[16], tm[16];
  const std::time_t now = std::time(nullptr);
  std::strftime(date, sizeof date, "%Y%m%d", std::gmtime(&now));
  std::strftime(tm, sizeof tm, "%H%M%S", std::gmtime(&now));
  // The slice a contour lies on: the nearest position along the normal, within half the spacing.
  double spacing = 1e300;
  for (std::size_t s = 1; s < ref.slices.size(); ++s) spacing = std::min(spacing, ref.slices[s].second - ref.slices[s - 1].second);
  if (!(spacing < 1e299 && spacing > 0)) spacing = 1e300;
  auto slice_of = [&](const std::vector<Vec3d>& poly, const std::string& roi) -> const std::string& {
    const double pos = poly[0][0] * ref.normal[0] + poly[0][1] * ref.normal[1] + poly[0][2] * ref.normal[2];
    auto best = ref.slices.begin();
    for (auto s = ref.slices.begin(); s != ref.slices.end(); ++s)
      if (std::fabs(s->second - pos) < std::fabs(best->second - pos)) best = s;
    if (std::fabs(best->second - pos) > 0.5 * spacing)
      throw InputError(path + ": ROI '" + roi + "' has a contour at " + decimal(pos) +
                       " mm along the slice normal, on none of the series' slices");
    return best->first;
  };

  gdcm::Writer w;  // (it owns the file: a gdcm::File is reference counted, never on the stack)
  gdcm::File& file = w.GetFile();
  gdcm::DataSet& ds = file.GetDataSet();
  put(ds, 0x0008, 0x0005, gdcm::VR::CS, "ISO_IR 100");
  put(ds, 0x0008, 0x0012, gdcm::VR::DA, date);
  put(ds, 0x0008, 0x0013, gdcm::VR::TM, tm);
  put(ds, 0x0008, 0x0016, gdcm::VR::UI, rtstruct_class);
  put(ds, 0x0008, 0x0018, gdcm::VR::UI, sop_uid);
  put(ds, 0x0008, 0x0020, gdcm::VR::DA, ref.study_date);
  put(ds, 0x0008, 0x0030, gdcm::VR::TM, ref.study_time);
  put(ds, 0x0008, 0x0050, gdcm::VR::SH, ref.accession_number);
  put(ds, 0x0008, 0x0060, gdcm::VR::CS, "RTSTRUCT");
  put(ds, 0x0008, 0x0070, gdcm::VR::LO, "lungmps");
  put(ds, 0x0008, 0x0090, gdcm::VR::PN, ref.referring_physician);
  put(ds, 0x0008, 0x103e, gdcm::VR::LO, description.substr(0, 64));
  put(ds, 0x0010, 0x0010, gdcm::VR::PN, ref.patient_name);
  put(ds, 0x0010, 0x0020, gdcm::VR::LO, ref.patient_id);
  put(ds, 0x0010, 0x0030, gdcm::VR::DA, ref.patient_birth_date);
  put(ds, 0x0010, 0x0040, gdcm::VR::CS, ref.patient_sex);
  put(ds, 0x0018, 0x1020, gdcm::VR::LO, "lungmps");
  put(ds, 0x0020, 0x000d, gdcm::VR::UI, ref.study_uid);
  put(ds, 0x0020, 0x000e, gdcm::VR::UI, series_uid);
  put(ds, 0x0020, 0x0010, gdcm::VR::SH, ref.study_id);
  put(ds, 0x0020, 0x0011, gdcm::VR::IS, "1");
  put(ds, 0x0020, 0x0013, gdcm::VR::IS, "1");
  put(ds, 0x3006, 0x0002, gdcm::VR::SH, label.substr(0, 16));
  put(ds, 0x3006, 0x0004, gdcm::VR::LO, description.substr(0, 64));
  put(ds, 0x3006, 0x0008, gdcm::VR::DA, date);
  put(ds, 0x3006, 0x0009, gdcm::VR::TM, tm);
  // Referenced Frame of Reference > RT Referenced Study > RT Referenced Series > Contour Images.
  {
    std::vector<gdcm::DataSet> images;
    for (const auto& [sop, pos] : ref.slices) {
      gdcm::DataSet im;
      put(im, 0x0008, 0x1150, gdcm::VR::UI, ref.sop_class_uid);
      put(im, 0x0008, 0x1155, gdcm::VR::UI, sop);
      images.push_back(im);
    }
    gdcm::DataSet series;
    put(series, 0x0020, 0x000e, gdcm::VR::UI, ref.series_uid);
    put_sequence(series, 0x3006, 0x0016, images);
    gdcm::DataSet study;
    put(study, 0x0008, 0x1150, gdcm::VR::UI,
        "1.2.840.10008.3.1.2.3.1");  // Detached Study Management (retired), as planning systems write it
    put(study, 0x0008, 0x1155, gdcm::VR::UI, ref.study_uid);
    put_sequence(study, 0x3006, 0x0014, {series});
    gdcm::DataSet fr;
    put(fr, 0x0020, 0x0052, gdcm::VR::UI, ref.frame_of_reference_uid);
    put_sequence(fr, 0x3006, 0x0012, {study});
    put_sequence(ds, 0x3006, 0x0010, {fr});
  }
  std::vector<gdcm::DataSet> roi_items, contour_items, observation_items;
  for (std::size_t r = 0; r < rois.size(); ++r) {
    const auto& roi = rois[r];
    const std::string number = std::to_string(roi.number);
    gdcm::DataSet ri;
    put(ri, 0x3006, 0x0022, gdcm::VR::IS, number);
    put(ri, 0x3006, 0x0024, gdcm::VR::UI, ref.frame_of_reference_uid);
    put(ri, 0x3006, 0x0026, gdcm::VR::LO, roi.name.substr(0, 64));
    put(ri, 0x3006, 0x0036, gdcm::VR::CS, "AUTOMATIC");
    roi_items.push_back(ri);
    std::vector<gdcm::DataSet> contours;
    for (const auto& poly : roi.contours) {
      if (poly.size() < 3) continue;
      gdcm::DataSet im;
      put(im, 0x0008, 0x1150, gdcm::VR::UI, ref.sop_class_uid);
      put(im, 0x0008, 0x1155, gdcm::VR::UI, slice_of(poly, roi.name));
      gdcm::DataSet c;
      put_sequence(c, 0x3006, 0x0016, {im});
      put(c, 0x3006, 0x0042, gdcm::VR::CS, "CLOSED_PLANAR");
      put(c, 0x3006, 0x0046, gdcm::VR::IS, std::to_string(poly.size()));
      std::string data;
      for (const auto& p : poly)
        for (int a = 0; a < 3; ++a) data += (data.empty() ? "" : "\\") + decimal(p[std::size_t(a)]);
      put(c, 0x3006, 0x0050, gdcm::VR::DS, data);
      contours.push_back(c);
    }
    gdcm::DataSet rc;
    const std::string lname = lower(roi.name);
    const char* colour = lname.find("gtv") != std::string::npos || lname.find("tumor") != std::string::npos ? "255\\0\\0"
                         : lname.find("left") != std::string::npos                                          ? "0\\128\\255"
                                                                                                            : "0\\200\\100";
    put(rc, 0x3006, 0x002a, gdcm::VR::IS, colour);
    put_sequence(rc, 0x3006, 0x0040, contours);
    put(rc, 0x3006, 0x0084, gdcm::VR::IS, number);
    contour_items.push_back(rc);
    gdcm::DataSet ob;
    put(ob, 0x3006, 0x0082, gdcm::VR::IS, std::to_string(r + 1));
    put(ob, 0x3006, 0x0084, gdcm::VR::IS, number);
    put(ob, 0x3006, 0x00a4, gdcm::VR::CS,
        lname.find("gtv") != std::string::npos || lname.find("tumor") != std::string::npos ? "GTV" : "ORGAN");
    put(ob, 0x3006, 0x00a6, gdcm::VR::PN, "");
    observation_items.push_back(ob);
  }
  put_sequence(ds, 0x3006, 0x0020, roi_items);
  put_sequence(ds, 0x3006, 0x0039, contour_items);
  put_sequence(ds, 0x3006, 0x0080, observation_items);
  gdcm::FileMetaInformation& meta = file.GetHeader();
  meta.SetDataSetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
  w.SetFileName(path.c_str());
  if (!w.Write()) throw InputError(path + ": cannot write the RTSTRUCT");
}

}  // namespace lungmps::seg
