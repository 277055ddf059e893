#include "segmentation/image_io.hpp"

#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkImageIOFactory.h>
#include <itkImageSeriesReader.h>
#include <itkMetaDataObject.h>
#include <itkVector.h>

#include <chrono>
#include <map>
#include <cctype>
#include <random>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "particles/error.hpp"
#include "particles/stderr_capture.hpp"
#include "segmentation/image_files.hpp"
#include "segmentation/image_io_internal.hpp"
#include "segmentation/itk_convert.hpp"

namespace lungmps::seg {

namespace fs = std::filesystem;

namespace io_detail {

// ITK descriptions may span lines; a stage's error is one line.
std::string one_line(const std::string& text) {
  std::string s = text;
  std::replace(s.begin(), s.end(), '\n', ' ');
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

// four_d: a 4-D volume whose fourth axis holds two or more phases is wanted (and nothing else).
void check_readable_volume(const std::string& path, unsigned components, bool four_d) {
  if (!fs::exists(path)) throw InputError(path + ": no such file or folder");
  check_image_header(path);
  StderrCapture quiet;  // ITK, MetaIO and the NIfTI library print their own warnings
  auto io = itk::ImageIOFactory::CreateImageIO(path.c_str(), itk::ImageIOFactory::FileModeEnum::ReadMode);
  if (!io) throw InputError(path + ": not an image format lungmps reads (DICOM folder, .nii/.nii.gz, .mha/.mhd, .nrrd)");
  try {
    io->SetFileName(path);
    io->ReadImageInformation();
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path + ": cannot read the image header (" + one_line(e.GetDescription()) + ")");
  }
  if (io->GetNumberOfDimensions() < 3)
    throw InputError(path + ": a " + std::to_string(io->GetNumberOfDimensions()) + "-D image; a 3-D volume is needed");
  if (four_d && (io->GetNumberOfDimensions() < 4 || io->GetDimensions(3) < 2))
    throw InputError(path +
                     ": a 3-D volume (one phase); a 4-D CT needs its phases along a fourth axis (or give the phases as "
                     "one file each, in order: PHASE_CTS=)");
  for (unsigned a = four_d ? 4 : 3; a < io->GetNumberOfDimensions(); ++a)
    if (io->GetDimensions(a) > 1)
      throw InputError(
          path + ": a " + std::to_string(io->GetNumberOfDimensions()) + "-D image with " + std::to_string(io->GetDimensions(a)) +
          " volumes along axis " + std::to_string(a) +
          (four_d ? "; a 4-D CT (phases along the fourth axis) is needed" : "; one 3-D volume is needed (e.g. one phase of a 4-D CT)"));
  if (io->GetNumberOfComponents() != components)
    throw InputError(path + ": has " + std::to_string(io->GetNumberOfComponents()) + " components per voxel; " +
                     (components == 1 ? std::string("a scalar image is needed") : std::to_string(components) + " are needed"));
  for (unsigned a = 0; a < 3; ++a)
    if (io->GetDimensions(a) < 2)
      throw InputError(path + ": axis " + std::to_string(a) + " has " + std::to_string(io->GetDimensions(a)) +
                       " voxel(s); a 3-D volume is needed");
  for (unsigned a = 0; a < 3; ++a) {
    if (!(io->GetSpacing(a) > 0) || !std::isfinite(io->GetSpacing(a)))
      throw InputError(path + ": voxel spacing " + std::to_string(io->GetSpacing(a)) + " along axis " + std::to_string(a) +
                       " is not positive");
    if (!std::isfinite(io->GetOrigin(a))) throw InputError(path + ": the origin is not finite");
    for (unsigned b = 0; b < 3; ++b)
      if (!std::isfinite(io->GetDirection(a)[b])) throw InputError(path + ": the direction matrix is not finite");
  }
  std::uint64_t payload = 0;
  try {
    payload = std::uint64_t(io->GetImageSizeInBytes());  // throws on an unknown pixel type
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path + ": cannot read the image header (" + one_line(e.GetDescription()) + ")");
  }
  // A header may promise any size: refuse what no CT is before anything is allocated.
  const double voxels = double(io->GetDimensions(0)) * double(io->GetDimensions(1)) * double(io->GetDimensions(2)) *
                        (four_d ? double(io->GetDimensions(3)) : 1.0);
  if (voxels > 4e9) throw InputError(path + ": the header gives " + std::to_string(voxels) + " voxels; that is not a CT lungmps can hold");
  check_image_file(path, payload);
}

template <typename T>
Volume<T> read_volume(const std::string& path) {
  check_readable_volume(path);
  return from_itk<T>(read_image<Image3<T>>(path));
}

template <typename T>
void write_volume(const std::string& path, const Volume<T>& v) {
  write_image(path, to_itk(v));
}

std::string tag(const itk::MetaDataDictionary& d, const std::string& key) {
  std::string v;
  itk::ExposeMetaData<std::string>(d, key, v);
  while (!v.empty() && (v.back() == ' ' || v.back() == '\0')) v.pop_back();
  return v;
}

CtVolume read_dicom_files(const std::string& dir, const std::string& uid, const std::vector<std::string>& files, CtReadInfo* info);

CtVolume read_dicom(const std::string& dir, const std::string& want_uid, CtReadInfo* info) {
  auto names = itk::GDCMSeriesFileNames::New();
  names->SetUseSeriesDetails(true);
  names->SetDirectory(dir);
  std::vector<std::string> uids;
  StderrCapture quiet;  // GDCM and ITK print warnings of their own
  try {
    uids = names->GetSeriesUIDs();
  } catch (const itk::ExceptionObject& e) {
    throw InputError(dir + ": cannot scan the DICOM folder (" + one_line(e.GetDescription()) + ")");
  }
  if (uids.empty()) throw InputError(dir + ": no DICOM series found in the folder");
  std::string uid = want_uid;
  if (uid.empty()) {
    if (uids.size() > 1) {
      std::string list;
      for (const auto& u : uids) list += (list.empty() ? " " : ", ") + u + " (" + std::to_string(names->GetFileNames(u).size()) + " files)";
      throw InputError(dir + ": holds " + std::to_string(uids.size()) + " DICOM series; pick one with --series UID:" + list);
    }
    uid = uids[0];
  } else {
    // GDCM series identifiers carry extra details after the UID; accept the bare UID as a prefix.
    auto it = std::find(uids.begin(), uids.end(), want_uid);
    if (it == uids.end()) it = std::find_if(uids.begin(), uids.end(), [&](const std::string& u) { return u.rfind(want_uid, 0) == 0; });
    if (it == uids.end()) throw InputError(dir + ": no DICOM series with UID " + want_uid);
    uid = *it;
  }
  return read_dicom_files(dir, uid, names->GetFileNames(uid), info);
}

CtVolume read_dicom_files(const std::string& dir, const std::string& uid, const std::vector<std::string>& files, CtReadInfo* info) {
  if (files.size() < 2)
    throw InputError(dir + ": series " + uid + " has " + std::to_string(files.size()) + " slice(s); a 3-D volume is needed");
  StderrCapture quiet;
  auto io = itk::GDCMImageIO::New();
  auto reader = itk::ImageSeriesReader<Image3<std::int16_t>>::New();
  reader->SetImageIO(io);
  reader->SetFileNames(files);
  reader->SetMetaDataDictionaryArrayUpdate(true);
  try {
    reader->Update();
  } catch (const itk::ExceptionObject& e) {
    throw InputError(dir + ": cannot read the DICOM series (" + one_line(e.GetDescription()) + ")");
  }
  const std::string modality = tag(io->GetMetaDataDictionary(), "0008|0060");
  if (!modality.empty() && modality != "CT") throw InputError(dir + ": the series has modality " + modality + ", not CT");

  // Slice positions along the slice normal: a missing or duplicated slice breaks the geometry.
  auto dicts = reader->GetMetaDataDictionaryArray();
  auto img = reader->GetOutput();
  const auto dir3 = img->GetDirection();
  std::vector<double> pos;
  for (std::size_t s = 0; s < dicts->size(); ++s) {
    std::string ipp = tag(*(*dicts)[s], "0020|0032");
    std::replace(ipp.begin(), ipp.end(), '\\', ' ');
    std::istringstream is(ipp);
    double p[3];
    if (!(is >> p[0] >> p[1] >> p[2])) throw InputError(files[s] + ": no ImagePositionPatient (0020,0032)");
    pos.push_back(p[0] * dir3(0, 2) + p[1] * dir3(1, 2) + p[2] * dir3(2, 2));
  }
  std::vector<double> gaps;
  for (std::size_t s = 1; s < pos.size(); ++s) gaps.push_back(pos[s] - pos[s - 1]);
  std::vector<double> sorted = gaps;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  for (std::size_t s = 0; s < gaps.size(); ++s) {
    if (std::fabs(gaps[s]) < 1e-3 * std::max(1.0, std::fabs(median)))
      throw InputError(files[s + 1] + ": duplicates the slice position of " + files[s]);
    if (std::fabs(gaps[s] - median) > 0.1 * std::fabs(median))
      throw InputError(dir + ": slice gap of " + std::to_string(gaps[s]) + " mm between " + fs::path(files[s]).filename().string() +
                       " and " + fs::path(files[s + 1]).filename().string() + " (the others are " + std::to_string(median) +
                       " mm): a slice is missing or the series is irregular");
  }
  auto vol = from_itk<std::int16_t>(img);
  // The slice axis spacing from the measured positions (GDCM may report the slice thickness).
  vol.grid.spacing[2] = std::fabs(median);
  if (info) {
    info->kind = "dicom";
    info->series_uid = uid;
    info->modality = modality;
    info->frame_of_reference_uid = tag(io->GetMetaDataDictionary(), "0020|0052");
    info->slices = files.size();
  }
  return vol;
}

// A CT in HU from float voxels (`what` names the file, or the file and phase, in errors).
CtVolume hu_volume(const std::string& what, const ImageGrid& grid, const float* data) {
  const std::size_t n = grid.voxel_count();
  float lo = 1e30f, hi = -1e30f;
  for (std::size_t i = 0; i < n; ++i) {
    const float x = data[i];
    if (!std::isfinite(x)) throw InputError(what + ": contains NaN or infinite values");
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  if (hi - lo < 50 || (lo >= 0 && hi <= 255 && hi - lo <= 10))
    throw InputError(what + ": values " + std::to_string(lo) + ".." + std::to_string(hi) +
                     " look like a mask or label map, not a CT in HU");
  CtVolume v;
  v.grid = grid;
  v.data.resize(n);
  for (std::size_t i = 0; i < n; ++i) v.data[i] = std::int16_t(std::lround(std::clamp(data[i], -32768.f, 32767.f)));
  return v;
}

}  // namespace io_detail

using namespace io_detail;

CtVolume read_ct(const std::string& path, const std::string& series_uid, CtReadInfo* info) {
  if (!fs::exists(path)) throw InputError(path + ": no such file or folder");
  CtVolume v;
  if (fs::is_directory(path)) {
    v = read_dicom(path, series_uid, info);
  } else {
    if (!series_uid.empty()) throw UsageError("--series applies to DICOM folders only; " + path + " is a file");
    // Read as float first so that values outside int16 or non-integer images are noticed.
    const auto f = read_volume<float>(path);
    v = hu_volume(path, f.grid, f.data.data());
    if (info) {
      info->kind = "volume";
      info->slices = v.grid.size[2];
    }
  }
  return v;
}

LabelVolume read_labels(const std::string& path) {
  auto f = read_volume<float>(path);
  LabelVolume v;
  v.grid = f.grid;
  v.data.resize(f.data.size());
  for (std::size_t i = 0; i < f.data.size(); ++i) {
    const float x = f.data[i];
    if (!std::isfinite(x) || x < 0 || x > 255 || x != std::floor(x))
      throw InputError(path + ": not a label map (voxel value " + std::to_string(x) + "; labels are integers 0..255)");
    v.data[i] = std::uint8_t(x);
  }
  return v;
}

void write_labels(const std::string& path, const LabelVolume& v) { write_volume(path, v); }
void write_ct(const std::string& path, const CtVolume& v) { write_volume(path, v); }
void write_float(const std::string& path, const Volume<float>& v) { write_volume(path, v); }

using VectorImage = itk::Image<itk::Vector<float, 3>, 3>;

void write_vector(const std::string& path, const VectorVolume& v) {
  auto img = allocate_like<VectorImage>(v.grid);
  auto* p = img->GetBufferPointer();
  for (std::size_t i = 0; i < v.data.size(); ++i)
    for (int a = 0; a < 3; ++a) p[i][a] = v.data[i][std::size_t(a)];
  write_image(path, img);
}

VectorVolume read_vector(const std::string& path) {
  check_readable_volume(path, 3);
  const auto img = read_image<VectorImage>(path);
  VectorVolume v(grid_of(img));
  const auto* p = img->GetBufferPointer();
  for (std::size_t i = 0; i < v.data.size(); ++i)
    for (int a = 0; a < 3; ++a) {
      v.data[i][std::size_t(a)] = p[i][a];
      if (!std::isfinite(p[i][a])) throw InputError(path + ": the displacement field has a non-finite value at voxel " + std::to_string(i));
    }
  return v;
}

void write_dicom_series(const std::string& dir, const CtVolume& v, const std::string& series_uid, const std::string& modality) {
  DicomSeriesSpec spec;
  spec.series_uid = series_uid;
  spec.modality = modality;
  write_dicom_series(dir, v, spec);
}

void write_dicom_series(const std::string& dir, const CtVolume& v, const DicomSeriesSpec& spec) {
  fs::create_directories(dir);
  const auto& g = v.grid;
  // UIDs under the 2.25 root (a UUID-like integer), unique per call and slice.
  std::mt19937_64 rng(std::uint64_t(std::chrono::steady_clock::now().time_since_epoch().count()) ^ std::random_device{}());
  struct {
    std::mt19937_64& r;
    std::string Generate() { return "2.25." + std::to_string(r() >> 1) + std::to_string(r() % 1000000000ULL); }
  } gen{rng};
  const std::string series = spec.series_uid.empty() ? gen.Generate() : spec.series_uid;
  const std::string study = spec.study_uid.empty() ? gen.Generate() : spec.study_uid;
  const std::string frame = spec.frame_uid.empty() ? gen.Generate() : spec.frame_uid;
  using Slice = itk::Image<std::int16_t, 2>;
  for (std::size_t k = 0; k < g.size[2]; ++k) {
    auto img = Slice::New();
    Slice::RegionType region;
    region.SetSize(0, g.size[0]);
    region.SetSize(1, g.size[1]);
    img->SetRegions(region);
    Slice::SpacingType sp;
    sp[0] = g.spacing[0];
    sp[1] = g.spacing[1];
    img->SetSpacing(sp);
    img->Allocate();
    std::copy(v.data.begin() + long(k * g.size[0] * g.size[1]), v.data.begin() + long((k + 1) * g.size[0] * g.size[1]),
              img->GetBufferPointer());
    auto io = itk::GDCMImageIO::New();
    io->KeepOriginalUIDOn();
    auto& d = img->GetMetaDataDictionary();
    const auto p = g.to_physical(0, 0, double(k));
    char buf[256];
    std::snprintf(buf, sizeof buf, "%.6f\\%.6f\\%.6f", p[0], p[1], p[2]);
    itk::EncapsulateMetaData<std::string>(d, "0020|0032", buf);
    std::snprintf(buf, sizeof buf, "%.6f\\%.6f\\%.6f\\%.6f\\%.6f\\%.6f", g.direction[0], g.direction[3], g.direction[6], g.direction[1],
                  g.direction[4], g.direction[7]);
    itk::EncapsulateMetaData<std::string>(d, "0020|0037", buf);
    std::snprintf(buf, sizeof buf, "%.6f\\%.6f", g.spacing[1], g.spacing[0]);
    itk::EncapsulateMetaData<std::string>(d, "0028|0030", buf);
    itk::EncapsulateMetaData<std::string>(d, "0018|0050", std::to_string(g.spacing[2]));
    itk::EncapsulateMetaData<std::string>(d, "0020|000e", series);
    itk::EncapsulateMetaData<std::string>(d, "0020|000d", study);
    itk::EncapsulateMetaData<std::string>(d, "0020|0052", frame);  // Frame of Reference UID, one per series
    itk::EncapsulateMetaData<std::string>(d, "0008|0018", gen.Generate());
    itk::EncapsulateMetaData<std::string>(d, "0008|0060", spec.modality);
    for (const auto& [key, value] : spec.tags) itk::EncapsulateMetaData<std::string>(d, key, value);
    itk::EncapsulateMetaData<std::string>(d, "0020|0013", std::to_string(k + 1));
    itk::EncapsulateMetaData<std::string>(d, "0028|0004", "MONOCHROME2");
    itk::EncapsulateMetaData<std::string>(d, "0028|1052", "0");
    itk::EncapsulateMetaData<std::string>(d, "0028|1053", "1");
    char name[64];
    std::snprintf(name, sizeof name, "%04zu.dcm", k);
    auto w = itk::ImageFileWriter<Slice>::New();
    w->SetInput(img);
    w->SetImageIO(io);
    w->SetFileName((fs::path(dir) / (spec.file_prefix + name)).string());
    try {
      w->Update();
    } catch (const itk::ExceptionObject& e) {
      throw InputError(dir + ": cannot write the DICOM series (" + std::string(e.GetDescription()) + ")");
    }
  }
}

}  // namespace lungmps::seg
