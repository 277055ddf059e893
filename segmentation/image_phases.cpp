// 4-D CT (segmentation/image_io.hpp): a 4-D volume file, or one DICOM folder of one series per
// phase, ordered by the first phase tag every series has.
#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageIOFactory.h>
#include <itkImageSeriesReader.h>
#include <itkMetaDataObject.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>

#include "segmentation/image_io_internal.hpp"
#include "segmentation/itk_convert.hpp"

namespace lungmps::seg {

using namespace io_detail;
namespace fs = std::filesystem;

namespace {

using Image4f = itk::Image<float, 4>;

// The phase tags, in the order they are tried: the first that every series has, with distinct
// numeric values, orders the phases.
struct PhaseTag {
  const char* key;
  const char* name;
};
constexpr PhaseTag kPhaseTags[] = {{"0020|9245", "(0020,9245) Nominal Percentage of Respiratory Phase"},
                                   {"0020|9241", "(0020,9241) Nominal Percentage of Cardiac Phase"},
                                   {"0020|0100", "(0020,0100) Temporal Position Identifier"},
                                   {"0020|9128", "(0020,9128) Temporal Position Index"},
                                   {"0008|103e", "the percentage in (0008,103E) Series Description"},
                                   {"0018|1060", "(0018,1060) Trigger Time"}};

bool parse_double(const std::string& text, double* v) {
  try {
    std::size_t used = 0;
    const double d = std::stod(text, &used);
    while (used < text.size() && text[used] == ' ') ++used;
    if (used != text.size() || !std::isfinite(d)) return false;
    *v = d;
    return true;
  } catch (const std::exception&) { return false; }
}

// The number before the last '%' of a series description ("CT 4D T=50%", "Gated, 50.0 %").
bool percent_in(const std::string& desc, double* v) {
  const auto pc = desc.rfind('%');
  if (pc == std::string::npos) return false;
  std::size_t e = pc;
  while (e > 0 && desc[e - 1] == ' ') --e;
  std::size_t b = e;
  while (b > 0 && (std::isdigit(static_cast<unsigned char>(desc[b - 1])) || desc[b - 1] == '.')) --b;
  return b < e && parse_double(desc.substr(b, e - b), v);
}

struct SeriesHead {
  std::string uid, instance_uid, description, modality;  // uid: GDCM's series identifier (the UID and details)
  std::vector<std::string> files;
  std::string rows, cols;
  std::map<std::string, std::string> tags;
};

PhaseScan scan_dicom_phases(const std::string& dir) {
  auto names = itk::GDCMSeriesFileNames::New();
  names->SetUseSeriesDetails(true);
  names->SetDirectory(dir);
  std::vector<std::string> uids;
  StderrCapture quiet;
  try {
    uids = names->GetSeriesUIDs();
  } catch (const itk::ExceptionObject& e) {
    throw InputError(dir + ": cannot scan the DICOM folder (" + one_line(e.GetDescription()) + ")");
  }
  std::vector<SeriesHead> heads;
  for (const auto& uid : uids) {
    SeriesHead h;
    h.uid = uid;
    h.files = names->GetFileNames(uid);
    if (h.files.empty()) continue;
    auto io = itk::GDCMImageIO::New();
    io->SetFileName(h.files.front());
    try {
      io->ReadImageInformation();
    } catch (const itk::ExceptionObject& e) {
      throw InputError(h.files.front() + ": cannot read the DICOM header (" + one_line(e.GetDescription()) + ")");
    }
    const auto& d = io->GetMetaDataDictionary();
    h.modality = tag(d, "0008|0060");
    h.description = tag(d, "0008|103e");
    h.instance_uid = tag(d, "0020|000e");
    h.rows = tag(d, "0028|0010");
    h.cols = tag(d, "0028|0011");
    for (const auto& t : kPhaseTags) h.tags[t.key] = tag(d, t.key);
    if (h.modality.empty() || h.modality == "CT") heads.push_back(std::move(h));
  }
  if (heads.empty()) throw InputError(dir + ": no CT series in the folder");
  auto label = [](const SeriesHead& h) {
    return "series " + (h.instance_uid.empty() ? h.uid : h.instance_uid) + (h.description.empty() ? "" : " ('" + h.description + "')");
  };
  if (heads.size() < 2)
    throw InputError(dir + ": holds one CT series (" + label(heads[0]) + "); a 4-D CT folder holds one series per phase");
  for (const auto& h : heads)
    if (h.files.size() != heads[0].files.size() || h.rows != heads[0].rows || h.cols != heads[0].cols)
      throw InputError(dir + ": " + label(h) + " has " + h.cols + " x " + h.rows + " x " + std::to_string(h.files.size()) + " voxels, " +
                       label(heads[0]) + " " + heads[0].cols + " x " + heads[0].rows + " x " + std::to_string(heads[0].files.size()) +
                       ": not the phases of one 4-D CT");
  PhaseScan scan;
  scan.kind = "dicom-series";
  std::string missing;
  for (const auto& t : kPhaseTags) {
    std::vector<double> vals;
    for (const auto& h : heads) {
      double v = 0;
      const std::string& text = h.tags.at(t.key);
      const bool ok = std::string(t.key) == "0008|103e" ? percent_in(text, &v) : parse_double(text, &v);
      if (!ok) {
        if (missing.empty()) missing = label(h);
        break;
      }
      vals.push_back(v);
    }
    if (vals.size() != heads.size()) continue;
    std::vector<std::size_t> order(heads.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return vals[a] < vals[b]; });
    bool distinct = true;
    for (std::size_t i = 1; i < order.size(); ++i) distinct = distinct && vals[order[i]] != vals[order[i - 1]];
    if (!distinct) continue;
    scan.order_by = t.name;
    for (auto i : order)
      scan.phases.push_back(
          {label(heads[i]), heads[i].instance_uid.empty() ? heads[i].uid : heads[i].instance_uid, vals[i], heads[i].uid, heads[i].files});
    return scan;
  }
  std::string tried;
  for (const auto& t : kPhaseTags) tried += (tried.empty() ? "" : ", ") + std::string(t.name);
  throw InputError(dir + ": " + std::to_string(heads.size()) + " CT series, but no phase tag orders them (" + missing +
                   " lacks one, or two series share a value; tried " + tried +
                   "): give the phases as one file each, in order (PHASE_CTS=)");
}

}  // namespace

PhaseScan scan_phases(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path + ": no such file or folder");
  if (fs::is_directory(path)) return scan_dicom_phases(path);
  check_readable_volume(path, 1, /*four_d=*/true);
  StderrCapture quiet;
  auto io = itk::ImageIOFactory::CreateImageIO(path.c_str(), itk::ImageIOFactory::FileModeEnum::ReadMode);
  io->SetFileName(path);
  io->ReadImageInformation();
  PhaseScan scan;
  scan.kind = "4d-volume";
  scan.order_by = "the fourth axis";
  const std::size_t n = io->GetDimensions(3);
  for (std::size_t k = 0; k < n; ++k)
    scan.phases.push_back({"volume " + std::to_string(k + 1) + " of " + std::to_string(n) + " along axis 4", "", double(k), "", {}});
  return scan;
}

void read_phases(const std::string& path, const PhaseScan& scan, const std::function<void(std::size_t, const CtVolume&)>& each) {
  if (scan.kind == "dicom-series") {
    for (std::size_t k = 0; k < scan.phases.size(); ++k)
      each(k, read_dicom_files(path, scan.phases[k].series_id, scan.phases[k].files, nullptr));
    return;
  }
  check_readable_volume(path, 1, /*four_d=*/true);
  const auto img = read_image<Image4f>(path);
  const ImageGrid g = grid_of(img);
  const std::size_t n = img->GetLargestPossibleRegion().GetSize()[3];
  if (n != scan.phases.size()) throw InputError(path + ": the file changed while it was read");
  for (std::size_t k = 0; k < n; ++k)
    each(k, hu_volume(path + " (phase " + std::to_string(k) + ")", g, img->GetBufferPointer() + k * g.voxel_count()));
}

void write_ct_4d(const std::string& path, const std::vector<CtVolume>& phases, double phase_spacing) {
  if (phases.size() < 2) throw UsageError(path + ": a 4-D CT needs two phases or more");
  const ImageGrid& g = phases[0].grid;
  using Image4s = itk::Image<std::int16_t, 4>;
  auto img = Image4s::New();
  Image4s::RegionType region;
  Image4s::SpacingType sp;
  Image4s::PointType org;
  Image4s::DirectionType dir;
  dir.SetIdentity();
  for (int a = 0; a < 3; ++a) {
    region.SetSize(a, g.size[a]);
    sp[a] = g.spacing[a];
    org[a] = g.origin[a];
    for (int b = 0; b < 3; ++b) dir(a, b) = g.direction[a * 3 + b];
  }
  region.SetSize(3, phases.size());
  sp[3] = phase_spacing;
  org[3] = 0;
  img->SetRegions(region);
  img->SetSpacing(sp);
  img->SetOrigin(org);
  img->SetDirection(dir);
  img->Allocate();
  for (std::size_t k = 0; k < phases.size(); ++k) {
    if (phases[k].grid.size != g.size) throw UsageError(path + ": phase " + std::to_string(k) + " has another grid than phase 0");
    std::copy(phases[k].data.begin(), phases[k].data.end(), img->GetBufferPointer() + k * g.voxel_count());
  }
  write_image(path, img);
}

}  // namespace lungmps::seg
