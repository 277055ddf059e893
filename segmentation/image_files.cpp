#include "segmentation/image_files.hpp"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "particles/error.hpp"

namespace lungmps::seg {

namespace fs = std::filesystem;

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  std::string tail = s.substr(s.size() - suffix.size());
  std::transform(tail.begin(), tail.end(), tail.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return tail == suffix;
}

// Reads the whole (decompressed) content of a file through zlib, which also reads plain files.
// Stops after `limit` bytes; throws on a corrupt stream.
std::string read_gz(const std::string& path, std::uint64_t limit) {
  gzFile f = gzopen(path.c_str(), "rb");
  if (!f) throw InputError(path + ": cannot open the file");
  std::string out;
  std::vector<char> buf(1 << 20);
  while (out.size() < limit) {
    const int n = gzread(f, buf.data(), unsigned(buf.size()));
    if (n < 0) {
      int err = 0;
      const std::string msg = gzerror(f, &err);
      gzclose(f);
      throw InputError(path + ": corrupt compressed data (" + msg + ")");
    }
    if (n == 0) break;
    out.append(buf.data(), std::size_t(n));
  }
  int err = 0;
  const char* msg = gzerror(f, &err);
  const std::string m = msg ? msg : "";
  gzclose(f);
  if (err != Z_OK && err != Z_STREAM_END && out.size() < limit)
    throw InputError(path + ": corrupt or truncated compressed data (" + m + ")");
  return out;
}

template <typename T>
T get(const std::string& h, std::size_t off, bool swap) {
  T v;
  std::memcpy(&v, h.data() + off, sizeof v);
  if (swap) {
    char* b = reinterpret_cast<char*>(&v);
    std::reverse(b, b + sizeof v);
  }
  return v;
}

void check_nifti(const std::string& path, std::uint64_t payload) {
  const bool gz = ends_with(path, ".gz");
  // The header first (at most 540 bytes), then the whole stream when the size must be counted.
  const std::string head = read_gz(path, 540);
  if (head.size() < 348) throw InputError(path + ": too short for a NIfTI header (" + std::to_string(head.size()) + " bytes)");
  const std::int32_t raw = get<std::int32_t>(head, 0, false);
  const std::int32_t swapped = get<std::int32_t>(head, 0, true);
  bool swap = false;
  int version = 0;
  if (raw == 348 || swapped == 348) { version = 1; swap = raw != 348; }
  else if (raw == 540 || swapped == 540) { version = 2; swap = raw != 540; }
  else throw InputError(path + ": not a NIfTI header (sizeof_hdr is " + std::to_string(raw) + ", 348 or 540 expected)");
  std::uint64_t offset = 0;
  if (version == 1) {
    const std::string magic = head.substr(344, 4);
    if (magic == std::string("ni1\0", 4)) return;  // header/image pair: ITK reads the .img
    if (magic != std::string("n+1\0", 4))
      throw InputError(path + ": the NIfTI magic string is missing (bytes 344-347); the header is corrupt");
    const float vo = get<float>(head, 108, swap);
    if (!(vo >= 348 && vo < 1e12)) throw InputError(path + ": NIfTI vox_offset " + std::to_string(vo) + " is not valid");
    offset = std::uint64_t(vo);
  } else {
    if (head.size() < 540) throw InputError(path + ": too short for a NIfTI-2 header");
    if (head.compare(4, 3, "n+2") != 0) return;
    const std::int64_t vo = get<std::int64_t>(head, 168, swap);
    if (vo < 540) throw InputError(path + ": NIfTI-2 vox_offset " + std::to_string(vo) + " is not valid");
    offset = std::uint64_t(vo);
  }
  const std::uint64_t need = offset + payload;
  std::uint64_t have = 0;
  if (gz) have = read_gz(path, need).size();
  else have = fs::file_size(path);
  if (have < need)
    throw InputError(path + ": truncated: " + std::to_string(have) + " bytes of data where the header needs " + std::to_string(need));
}

void check_metaimage(const std::string& path, std::uint64_t payload) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot open the file");
  std::string line, data_file;
  bool compressed = false;
  long header_size = 0;
  std::uint64_t header_end = 0;
  // The header is text up to and including the ElementDataFile line.
  for (int n = 0; n < 200 && std::getline(f, line); ++n) {
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    auto trim = [](std::string s) {
      while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
      std::size_t b = 0;
      while (b < s.size() && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
      return s.substr(b);
    };
    const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    if (key == "CompressedData") compressed = value == "True" || value == "true" || value == "1";
    if (key == "HeaderSize") header_size = std::atol(value.c_str());
    if (key == "ElementDataFile") {
      data_file = value;
      header_end = std::uint64_t(f.tellg());
      break;
    }
  }
  if (data_file.empty()) return;  // ITK's own checks apply
  if (compressed) {
    // Deflate packs at most about 1032:1: a header cannot promise more than that from its file.
    if (data_file == "LOCAL" && (fs::file_size(path) - header_end) * 1100 < payload)
      throw InputError(path + ": the header promises " + std::to_string(payload) + " bytes of voxel data; " +
                       std::to_string(fs::file_size(path) - header_end) + " compressed bytes cannot hold them");
    return;
  }
  if (data_file == "LOCAL") {
    const std::uint64_t have = fs::file_size(path) - header_end;
    if (have < payload)
      throw InputError(path + ": truncated: " + std::to_string(have) + " bytes of data where the header needs " + std::to_string(payload));
    return;
  }
  if (data_file == "LIST" || data_file.find('%') != std::string::npos) return;
  const fs::path raw = fs::path(path).parent_path() / data_file;
  if (!fs::exists(raw)) throw InputError(path + ": its data file " + raw.string() + " does not exist");
  const std::uint64_t have = fs::file_size(raw);
  if (have < payload + std::uint64_t(std::max(0L, header_size)))
    throw InputError(raw.string() + ": truncated: " + std::to_string(have) + " bytes where " + path + " needs " + std::to_string(payload));
}


void check_nrrd(const std::string& path, std::uint64_t payload) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot open the file");
  std::string line, encoding = "raw";
  bool detached = false;
  std::uint64_t header_end = 0;
  bool ended = false;
  for (int n = 0; n < 500 && std::getline(f, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) {
      header_end = std::uint64_t(f.tellg());
      ended = true;
      break;
    }
    const auto colon = line.find(':');
    if (line[0] == '#' || colon == std::string::npos) continue;
    std::string key = line.substr(0, colon), value = line.substr(colon + 1);
    if (!value.empty() && value[0] == '=') continue;  // key/value pairs "key:=value"
    while (!value.empty() && value[0] == ' ') value.erase(0, 1);
    if (key == "encoding") encoding = value;
    if (key == "data file" || key == "datafile") detached = true;
  }
  if (!ended || detached) return;  // ITK's own checks apply
  const std::uint64_t have = fs::file_size(path) - header_end;
  std::uint64_t need = payload;
  if (encoding == "gzip" || encoding == "gz" || encoding == "bzip2" || encoding == "bz2") need = payload / 1100;
  else if (encoding == "ascii" || encoding == "text" || encoding == "txt" || encoding == "hex") need = payload / 8;
  if (have < need)
    throw InputError(path + ": truncated: " + std::to_string(have) + " bytes of " + encoding + " data where the header needs " +
                     std::to_string(payload) + " bytes of voxels");
}

}  // namespace

void check_image_file(const std::string& path, std::uint64_t payload_bytes) {
  if (ends_with(path, ".nii") || ends_with(path, ".nii.gz")) check_nifti(path, payload_bytes);
  else if (ends_with(path, ".mha") || ends_with(path, ".mhd")) check_metaimage(path, payload_bytes);
  else if (ends_with(path, ".nrrd") || ends_with(path, ".nhdr")) check_nrrd(path, payload_bytes);
}

}  // namespace lungmps::seg
