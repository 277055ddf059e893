#pragma once
// DICOM data-set helpers the RTSTRUCT reader and writer share (segmentation/ only).
#include <gdcmDataSet.h>
#include <gdcmSequenceOfItems.h>

#include <cctype>
#include <cstdint>
#include <string>
#include <vector>

namespace lungmps::seg::dicom_detail {

// A data element's text, without DICOM's padding ("" where it is absent).
inline std::string value(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element) {
  const gdcm::Tag t(group, element);
  if (!ds.FindDataElement(t)) return "";
  const gdcm::ByteValue* bv = ds.GetDataElement(t).GetByteValue();
  if (!bv) return "";
  std::string s(bv->GetPointer(), bv->GetLength());
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  std::size_t a = 0;
  while (a < s.size() && s[a] == ' ') ++a;
  return s.substr(a);
}

// The items of a sequence (empty when it is absent).
inline std::vector<const gdcm::DataSet*> items(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element) {
  std::vector<const gdcm::DataSet*> out;
  const gdcm::Tag t(group, element);
  if (!ds.FindDataElement(t)) return out;
  const auto sq = ds.GetDataElement(t).GetValueAsSQ();
  if (!sq) return out;
  for (gdcm::SequenceOfItems::SizeType i = 1; i <= sq->GetNumberOfItems(); ++i) out.push_back(&sq->GetItem(i).GetNestedDataSet());
  return out;
}

inline std::string lower(std::string s) {
  for (auto& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace lungmps::seg::dicom_detail
