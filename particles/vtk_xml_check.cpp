#include "particles/vtk_xml_check.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <vector>

#include "particles/error.hpp"

namespace lungmps {

namespace {

struct Element {
  std::string name;
  std::map<std::string, std::string> attr;
  bool closed = false;  // <.../>
};

class Checker {
 public:
  Checker(const std::string& path, const std::string& all) : path_(path), s_(all), bytes_(double(all.size())) {}

  void run() {
    skip_prolog();
    std::vector<std::string> stack;
    bool root_seen = false;
    while (true) {
      // Character data up to the next tag.
      const std::size_t lt = s_.find('<', pos_);
      const std::string text = s_.substr(pos_, lt == std::string::npos ? std::string::npos : lt - pos_);
      if (!blank(text) && (stack.empty() || !text_allowed(stack.back())))
        fail("text outside a data element near byte " + std::to_string(pos_));
      if (lt == std::string::npos) break;
      pos_ = lt;
      if (s_.compare(pos_, 4, "<!--") == 0) {
        const auto e = s_.find("-->", pos_);
        if (e == std::string::npos) fail("an unterminated comment");
        pos_ = e + 3;
        continue;
      }
      if (s_.compare(pos_, 2, "</") == 0) {
        const std::string name = read_name(pos_ + 2);
        skip_ws();
        if (pos_ >= s_.size() || s_[pos_] != '>') fail("a malformed end tag </" + name + ">");
        ++pos_;
        if (stack.empty() || stack.back() != name) fail("end tag </" + name + "> does not close the open element");
        stack.pop_back();
        if (stack.empty()) break;  // the root closed
        continue;
      }
      Element el = read_start_tag();
      const std::string parent = stack.empty() ? "" : stack.back();
      if (parent.empty() && (root_seen || el.name != "VTKFile")) fail("the root element must be one <VTKFile>");
      if (!parent.empty() && !child_allowed(parent, el.name)) fail("element <" + el.name + "> cannot be inside <" + parent + ">");
      root_seen = true;
      check_attributes(el);
      if (el.name == "AppendedData") {
        appended(el);
        return;
      }
      if (!el.closed) stack.push_back(el.name);
    }
    if (!root_seen) fail("no <VTKFile> element");
    if (!stack.empty()) fail("the file ends inside <" + stack.back() + "> (truncated?)");
    if (!blank(s_.substr(pos_))) fail("data after </VTKFile>");
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw InputError(path_ + ": not a valid VTK XML file: " + what); }

  static bool blank(const std::string& t) {
    return std::all_of(t.begin(), t.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)); });
  }
  static bool text_allowed(const std::string& e) { return e == "DataArray" || e == "Array" || e == "Value"; }
  static bool child_allowed(const std::string& parent, const std::string& child) {
    static const std::map<std::string, std::set<std::string>> tree = {{"VTKFile", {"UnstructuredGrid", "AppendedData"}},
                                                                      {"UnstructuredGrid", {"FieldData", "Piece"}},
                                                                      {"FieldData", {"DataArray", "Array"}},
                                                                      {"Piece", {"PointData", "CellData", "Points", "Cells", "FieldData"}},
                                                                      {"PointData", {"DataArray", "Array"}},
                                                                      {"CellData", {"DataArray", "Array"}},
                                                                      {"Points", {"DataArray"}},
                                                                      {"Cells", {"DataArray"}},
                                                                      {"DataArray", {"InformationKey"}},
                                                                      {"Array", {"InformationKey"}},
                                                                      {"InformationKey", {"Value"}}};
    auto it = tree.find(parent);
    return it != tree.end() && it->second.count(child);
  }

  void skip_ws() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
  }
  void skip_prolog() {
    skip_ws();
    if (s_.compare(pos_, 5, "<?xml") == 0) {
      const auto e = s_.find("?>", pos_);
      if (e == std::string::npos) fail("an unterminated XML declaration");
      pos_ = e + 2;
    }
  }
  std::string read_name(std::size_t from) {
    pos_ = from;
    const std::size_t b = pos_;
    while (pos_ < s_.size() &&
           (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_' || s_[pos_] == ':' || s_[pos_] == '-' || s_[pos_] == '.'))
      ++pos_;
    if (pos_ == b) fail("a tag without a name near byte " + std::to_string(b));
    return s_.substr(b, pos_ - b);
  }

  Element read_start_tag() {
    Element el;
    el.name = read_name(pos_ + 1);
    while (true) {
      const std::size_t before = pos_;
      skip_ws();
      if (pos_ >= s_.size()) fail("the file ends inside <" + el.name + "> (truncated?)");
      if (s_[pos_] == '>') {
        ++pos_;
        return el;
      }
      if (s_.compare(pos_, 2, "/>") == 0) {
        pos_ += 2;
        el.closed = true;
        return el;
      }
      if (pos_ == before) fail("attributes of <" + el.name + "> are not separated by spaces");
      const std::string a = read_name(pos_);
      if (pos_ + 1 >= s_.size() || s_[pos_] != '=' || s_[pos_ + 1] != '"') fail("attribute " + a + " of <" + el.name + "> is malformed");
      const std::size_t vb = pos_ + 2, ve = s_.find('"', vb);
      if (ve == std::string::npos) fail("the file ends inside attribute " + a + " (truncated?)");
      const std::string v = s_.substr(vb, ve - vb);
      if (v.find('<') != std::string::npos || v.find('>') != std::string::npos)
        fail("attribute " + a + " of <" + el.name + "> is malformed");
      if (el.attr.count(a)) fail("attribute " + a + " of <" + el.name + "> is given twice");
      el.attr[a] = v;
      pos_ = ve + 1;
    }
  }

  const std::string& need(const Element& el, const char* a) const {
    auto it = el.attr.find(a);
    if (it == el.attr.end()) fail("<" + el.name + "> has no " + a + " attribute");
    return it->second;
  }
  void one_of(const Element& el, const char* a, const std::set<std::string>& known, bool required) const {
    auto it = el.attr.find(a);
    if (it == el.attr.end()) {
      if (required) fail("<" + el.name + "> has no " + a + " attribute");
      return;
    }
    if (!known.count(it->second)) fail(std::string(a) + "=\"" + it->second.substr(0, 40) + "\" of <" + el.name + "> is not known");
  }
  double number(const Element& el, const char* a, double lo, double hi) const {
    const std::string& v = el.attr.at(a);
    char* end = nullptr;
    const double x = std::strtod(v.c_str(), &end);
    if (v.empty() || !end || *end != '\0' || !std::isfinite(x) || x < lo || x > hi) {
      char range[96];
      std::snprintf(range, sizeof range, "[%g, %g]", lo, hi);
      fail(std::string(a) + "=\"" + v.substr(0, 40) + "\" of <" + el.name + "> is not a number in " + range);
    }
    return x;
  }
  void optional_number(const Element& el, const char* a, double lo, double hi) const {
    if (el.attr.count(a)) (void)number(el, a, lo, hi);
  }

  void check_attributes(const Element& el) {
    // Sizes a header can promise: zlib packs at most about 1032:1.
    const double max_count = 1100 * bytes_;
    if (el.name == "VTKFile") {
      one_of(el, "type", {"UnstructuredGrid"}, true);
      need(el, "version");
      one_of(el, "byte_order", {"LittleEndian", "BigEndian"}, true);
      one_of(el, "header_type", {"UInt32", "UInt64"}, false);
      one_of(el, "compressor", {"vtkZLibDataCompressor", "vtkLZ4DataCompressor", "vtkLZMADataCompressor"}, false);
      wide_ = el.attr.count("header_type") && el.attr.at("header_type") == "UInt64";
      compressed_ = el.attr.count("compressor") > 0;
      little_ = el.attr.at("byte_order") == "LittleEndian";
    } else if (el.name == "Piece") {
      need(el, "NumberOfPoints");
      need(el, "NumberOfCells");
      (void)number(el, "NumberOfPoints", 0, max_count);
      (void)number(el, "NumberOfCells", 0, max_count);
    } else if (el.name == "DataArray" || el.name == "Array") {
      one_of(el, "type",
             {"Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Float32", "Float64", "String", "Bit", "Char",
              "IdType"},
             true);
      need(el, "Name");
      one_of(el, "format", {"ascii", "binary", "appended"}, true);
      optional_number(el, "NumberOfComponents", 1, 1024);
      optional_number(el, "NumberOfTuples", 0, max_count);
      if (el.attr.at("format") == "appended") {
        need(el, "offset");
        offsets_.push_back(number(el, "offset", 0, bytes_));
      }
    } else if (el.name == "AppendedData") {
      one_of(el, "encoding", {"raw", "base64"}, true);
    } else if (el.name == "InformationKey") {
      need(el, "name");
      need(el, "location");
    } else if (el.name == "Value") {
      optional_number(el, "index", 0, 1e9);
    }
  }

  // <AppendedData encoding="raw"> _<blocks></AppendedData></VTKFile>: each array's block header
  // (a byte count, or block count, block size, last block size and the compressed sizes) must
  // fit in the file, and the file must end with the closing tags (else it is truncated).
  void appended(const Element& el) {
    const auto underscore = s_.find('_', pos_);
    if (underscore == std::string::npos || !blank(s_.substr(pos_, underscore - pos_))) fail("<AppendedData> has no '_' marker");
    const auto close = s_.rfind("</AppendedData>");
    if (close == std::string::npos || close < underscore) fail("the file ends inside <AppendedData> (truncated?)");
    std::string tail = s_.substr(close + std::strlen("</AppendedData>"));
    tail.erase(std::remove_if(tail.begin(), tail.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)); }), tail.end());
    if (tail != "</VTKFile>") fail("the file does not end with </VTKFile> (truncated?)");
    if (el.attr.at("encoding") != "raw") return;  // base64: VTK checks its own decoding
    if (!little_) return;                         // the words below are read little-endian
    const std::size_t base = underscore + 1, end = close, w = wide_ ? 8 : 4;
    auto word = [&](std::size_t at) -> double {
      if (at + w > end) fail("an appended block header at byte " + std::to_string(at) + " runs past the data (truncated?)");
      std::uint64_t v = 0;
      std::memcpy(&v, s_.data() + at, w);
      return double(v);
    };
    const double room = double(end - base);
    for (double off : offsets_) {
      if (off >= room) fail("an array's offset " + std::to_string(off) + " lies outside the appended data (truncated?)");
      const std::size_t h = base + std::size_t(off);
      if (!compressed_) {
        if (word(h) > room) fail("an array claims " + std::to_string(word(h)) + " bytes, more than the file holds");
        continue;
      }
      const double nblocks = word(h), block = word(h + w), last = word(h + 2 * w);
      if (nblocks * double(w) > room || block > room * 1100 || last > block)
        fail("the compressed block header at byte " + std::to_string(h) + " is not valid");
      double packed = 0;
      for (std::size_t b = 0; b < std::size_t(nblocks); ++b) packed += word(h + (3 + b) * w);
      if (packed > room || nblocks * block > room * 1100)
        fail("the compressed block header at byte " + std::to_string(h) + " promises more data than the file holds");
    }
  }

  const std::string& path_;
  const std::string& s_;
  double bytes_;
  std::size_t pos_ = 0;
  bool wide_ = false, compressed_ = false, little_ = true;
  std::vector<double> offsets_;
};

}  // namespace

void check_vtk_xml_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot open the file");
  const std::string all((std::istreambuf_iterator<char>(f)), {});
  Checker(path, all).run();
}

}  // namespace lungmps
