#pragma once
// What the 3-D and the 4-D image readers share (segmentation/ only): the header checks, ITK's
// reader and writer with one-line errors, DICOM tags and series, HU volumes.
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkMetaDataDictionary.h>

#include <string>
#include <vector>

#include "particles/error.hpp"
#include "particles/stderr_capture.hpp"
#include "segmentation/image_io.hpp"

namespace lungmps::seg::io_detail {

// ITK descriptions may span lines; a stage's error is one line.
std::string one_line(const std::string& text);
// The checks before anything is read: the file exists, its header is a 3-D volume (or, with
// four_d, a 4-D one with two or more phases) of `components` per voxel, its size one a CT can have.
void check_readable_volume(const std::string& path, unsigned components = 1, bool four_d = false);
// A DICOM tag's value ("" where absent).
std::string tag(const itk::MetaDataDictionary& d, const std::string& key);
// One DICOM series from its slice files, in HU.
CtVolume read_dicom_files(const std::string& dir, const std::string& uid, const std::vector<std::string>& files, CtReadInfo* info);
// A CT in HU from float voxels (`what` names the file, or the file and phase, in errors).
CtVolume hu_volume(const std::string& what, const ImageGrid& grid, const float* data);

// Reads an image file whose header check_readable_volume has passed; a short read is an error.
template <typename Image>
typename Image::Pointer read_image(const std::string& path) {
  auto reader = itk::ImageFileReader<Image>::New();
  reader->SetFileName(path);
  StderrCapture quiet;
  try {
    reader->Update();
  } catch (const itk::ExceptionObject& e) { throw InputError(path + ": cannot read the image (" + one_line(e.GetDescription()) + ")"); }
  const std::string said = quiet.release();
  // MetaIO reports a short read on stderr only.
  if (said.find("not read completely") != std::string::npos || said.find("Cannot open data file") != std::string::npos)
    throw InputError(path + ": cannot read the image data (" + StderrCapture::first_line(said) + ")");
  return reader->GetOutput();
}

template <typename ImgPtr>
void write_image(const std::string& path, const ImgPtr& img) {
  auto writer = itk::ImageFileWriter<typename ImgPtr::ObjectType>::New();
  writer->SetFileName(path);
  writer->SetInput(img);
  writer->SetUseCompression(true);
  try {
    writer->Update();
  } catch (const itk::ExceptionObject& e) { throw InputError(path + ": cannot write the image (" + std::string(e.GetDescription()) + ")"); }
}

}  // namespace lungmps::seg::io_detail
