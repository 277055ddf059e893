#include "segmentation/image_files.hpp"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <map>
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

// payload_known false: the header only (before ITK reads it).
void check_nifti(const std::string& path, std::uint64_t payload, bool payload_known = true) {
  const bool gz = ends_with(path, ".gz");
  // The header first (at most 540 bytes), then the whole stream when the size must be counted.
  const std::string head = read_gz(path, 540);
  if (head.size() < 348) throw InputError(path + ": too short for a NIfTI header (" + std::to_string(head.size()) + " bytes)");
  const std::int32_t raw = get<std::int32_t>(head, 0, false);
  const std::int32_t swapped = get<std::int32_t>(head, 0, true);
  bool swap = false;
  int version = 0;
  if (raw == 348 || swapped == 348) {
    version = 1;
    swap = raw != 348;
  } else if (raw == 540 || swapped == 540) {
    version = 2;
    swap = raw != 540;
  } else throw InputError(path + ": not a NIfTI header (sizeof_hdr is " + std::to_string(raw) + ", 348 or 540 expected)");
  std::uint64_t offset = 0;
  if (version == 1) {
    // dim[0] 1..7 and dim[1..dim0] >= 1; every float of the geometry finite (pixdim, scaling,
    // the quaternion and the affine): ITK's NIfTI reader aborts (vnl assert_finite) on a
    // non-finite orientation (found by make fuzz).
    const int nd = get<std::int16_t>(head, 40, swap);
    if (nd < 1 || nd > 7) throw InputError(path + ": NIfTI dim[0] = " + std::to_string(nd) + " is not 1 to 7 (corrupt header)");
    for (int k = 1; k <= nd; ++k)
      if (get<std::int16_t>(head, std::size_t(40 + 2 * k), swap) < 1)
        throw InputError(path + ": NIfTI dim[" + std::to_string(k) + "] is not positive (corrupt header)");
    for (std::size_t off = 76; off < 140; off += 4)
      if (!std::isfinite(get<float>(head, off, swap)))
        throw InputError(path + ": the NIfTI header holds a non-finite number at byte " + std::to_string(off));
    for (std::size_t off = 256; off < 328; off += 4)
      if (!std::isfinite(get<float>(head, off, swap)))
        throw InputError(path + ": the NIfTI orientation (quatern/qoffset/srow) holds a non-finite number at byte " + std::to_string(off));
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
  if (!payload_known) return;
  const std::uint64_t need = offset + payload;
  std::uint64_t have = 0;
  if (gz) have = read_gz(path, need).size();
  else have = fs::file_size(path);
  if (have < need)
    throw InputError(path + ": truncated: " + std::to_string(have) + " bytes of data where the header needs " + std::to_string(need));
}

struct MetaHeader {
  std::map<std::string, std::string> field;
  std::uint64_t header_end = 0;
};

std::string trim(std::string s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  std::size_t b = 0;
  while (b < s.size() && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  return s.substr(b);
}

// The MetaImage header, strictly: "Key = Value" lines of printable text up to ElementDataFile,
// NDims 1..4, DimSize and ElementSpacing/ElementSize positive, ElementDataFile LOCAL or one file
// name. ITK's MetaIO reads far less strictly and divides by zero, loops or reads a garbage file
// name on what it lets through (found by make fuzz).
MetaHeader read_metaimage_header(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot open the file");
  MetaHeader h;
  std::string line;
  int n = 0;
  for (; n < 200 && std::getline(f, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    for (char c : line)
      if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) > 126)
        throw InputError(path + ": header line " + std::to_string(n + 1) + " holds non-text bytes (not a MetaImage header, or corrupt)");
    if (trim(line).empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) throw InputError(path + ": header line " + std::to_string(n + 1) + " is not 'Key = Value'");
    const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    h.field[key] = value;
    if (key == "ElementDataFile") {
      h.header_end = std::uint64_t(f.tellg());
      break;
    }
  }
  if (!h.field.count("ElementDataFile")) throw InputError(path + ": the MetaImage header has no ElementDataFile line");
  auto numbers = [&](const std::string& key) {
    std::vector<double> v;
    std::istringstream is(h.field.at(key));
    std::string tok;
    while (is >> tok) {
      char* end = nullptr;
      const double x = std::strtod(tok.c_str(), &end);
      if (!end || *end != '\0' || !std::isfinite(x))
        throw InputError(path + ": " + key + " '" + h.field.at(key) + "' is not a list of numbers");
      v.push_back(x);
    }
    return v;
  };
  if (!h.field.count("NDims")) throw InputError(path + ": the MetaImage header has no NDims");
  const auto nd = numbers("NDims");
  if (nd.size() != 1 || nd[0] < 1 || nd[0] > 4 || nd[0] != std::floor(nd[0]))
    throw InputError(path + ": NDims '" + h.field["NDims"] + "' is not 1 to 4");
  const std::size_t dims = std::size_t(nd[0]);
  if (!h.field.count("DimSize")) throw InputError(path + ": the MetaImage header has no DimSize");
  const auto ds = numbers("DimSize");
  if (ds.size() != dims)
    throw InputError(path + ": DimSize has " + std::to_string(ds.size()) + " values for NDims " + std::to_string(dims));
  for (double d : ds)
    if (d < 1 || d > 1e6 || d != std::floor(d))
      throw InputError(path + ": DimSize '" + h.field["DimSize"] + "' is not positive whole numbers");
  for (const char* key : {"ElementSpacing", "ElementSize"})
    if (h.field.count(key)) {
      const auto sp = numbers(key);
      if (sp.size() < dims)
        throw InputError(path + ": " + key + " has " + std::to_string(sp.size()) + " values for NDims " + std::to_string(dims));
      for (double x : sp)
        if (!(x > 0)) throw InputError(path + ": " + key + " '" + h.field[key] + "' is not positive");
    }
  if (h.field.count("CompressedDataSize")) {
    const auto c = numbers("CompressedDataSize");
    if (c.size() != 1 || !(c[0] > 0))
      throw InputError(path + ": CompressedDataSize '" + h.field["CompressedDataSize"] + "' is not positive");
  }
  const std::string& df = h.field["ElementDataFile"];
  if (df.empty() || df == "LIST" || df.find('%') != std::string::npos || df.rfind("LIST", 0) == 0)
    throw InputError(path + ": ElementDataFile '" + df + "': lungmps reads LOCAL data or one data file, not lists or patterns");
  return h;
}

void check_metaimage(const std::string& path, std::uint64_t payload) {
  const MetaHeader h = read_metaimage_header(path);
  auto flag = [&](const char* key) {
    auto it = h.field.find(key);
    return it != h.field.end() && (it->second == "True" || it->second == "true" || it->second == "1");
  };
  const bool compressed = flag("CompressedData");
  const std::string& data_file = h.field.at("ElementDataFile");
  std::error_code ec;
  const std::uint64_t file_bytes = fs::file_size(path, ec);
  if (ec) throw InputError(path + ": cannot read its size");
  const std::uint64_t local = file_bytes > h.header_end ? file_bytes - h.header_end : 0;
  if (data_file == "LOCAL") {
    // Deflate packs at most about 1032:1: a header cannot promise more than that from its file.
    if (compressed ? local * 1100 < payload : local < payload)
      throw InputError(path + ": truncated: " + std::to_string(local) + (compressed ? " compressed" : "") +
                       " bytes of data where the header needs " + std::to_string(payload));
    return;
  }
  const fs::path raw = fs::path(data_file).is_absolute() ? fs::path(data_file) : fs::path(path).parent_path() / data_file;
  if (!fs::is_regular_file(raw, ec)) throw InputError(path + ": its data file " + raw.string() + " does not exist");
  const std::uint64_t have = fs::file_size(raw, ec);
  long header_size = 0;
  if (h.field.count("HeaderSize")) header_size = std::atol(h.field.at("HeaderSize").c_str());
  if (ec || (compressed ? have * 1100 < payload : have < payload + std::uint64_t(std::max(0L, header_size))))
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

void check_image_header(const std::string& path) {
  if (ends_with(path, ".mha") || ends_with(path, ".mhd")) (void)read_metaimage_header(path);
  else if (ends_with(path, ".nii") || ends_with(path, ".nii.gz")) check_nifti(path, 0, false);
}

void check_image_file(const std::string& path, std::uint64_t payload_bytes) {
  if (ends_with(path, ".nii") || ends_with(path, ".nii.gz")) check_nifti(path, payload_bytes);
  else if (ends_with(path, ".mha") || ends_with(path, ".mhd")) check_metaimage(path, payload_bytes);
  else if (ends_with(path, ".nrrd") || ends_with(path, ".nhdr")) check_nrrd(path, payload_bytes);
}

}  // namespace lungmps::seg
