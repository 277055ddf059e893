#include "particles/config.hpp"

#include <filesystem>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "particles/error.hpp"
#include "particles/format.hpp"

namespace lungmps {

namespace {
std::string fmt_num(double x) { return format_number(x, 10); }
std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string r;
  for (std::size_t i = 0; i < v.size(); ++i) r += (i ? sep : "") + v[i];
  return r;
}
}  // namespace

bool Range::contains(double x) const {
  if (!std::isfinite(x)) return false;
  if (lo_open ? !(x > lo) : !(x >= lo)) return false;
  if (hi_open ? !(x < hi) : !(x <= hi)) return false;
  return true;
}

std::string Range::str() const {
  std::string a = lo <= -1e299 ? "(-inf" : (lo_open ? "(" : "[") + fmt_num(lo);
  std::string b = hi >= 1e299 ? "inf)" : fmt_num(hi) + (hi_open ? ")" : "]");
  return a + ", " + b;
}

namespace {
// What an absent object reads as; static, so that copies of a reader never point into each other.
const nlohmann::json& empty_object() {
  static const nlohmann::json e = nlohmann::json::object();
  return e;
}
}  // namespace

ConfigReader::ConfigReader(const nlohmann::json& doc, std::string source) : sh_(std::make_shared<Shared>()) {
  sh_->source = std::move(source);
  if (!doc.is_object() && !doc.is_null()) throw UsageError(sh_->source + ": the top level must be a JSON object");
  // The reader owns its document: a temporary may be passed.
  sh_->doc = doc.is_null() ? nlohmann::json::object() : doc;
  obj_ = &sh_->doc;
}

ConfigReader::ConfigReader(const nlohmann::json* obj, std::shared_ptr<Shared> sh, std::string path)
    : obj_(obj), sh_(std::move(sh)), path_(std::move(path)) {
  if (!obj_) obj_ = &empty_object();
}

namespace {
// JSON-pointer tokens: a user's key (a material's name) may hold '~' or '/' (found by make fuzz).
std::string pointer_token(const std::string& key) {
  std::string t;
  for (char c : key) {
    if (c == '~') t += "~0";
    else if (c == '/') t += "~1";
    else t += c;
  }
  return t;
}
}  // namespace

std::string ConfigReader::where(const std::string& key) const {
  // "/materials/lung~1left/poisson_ratio" -> "materials.lung/left.poisson_ratio"
  std::string p;
  for (std::size_t i = 0; i < path_.size(); ++i) {
    if (path_[i] == '/') {
      if (!p.empty()) p += '.';
    } else if (path_[i] == '~' && i + 1 < path_.size()) {
      p += path_[i + 1] == '1' ? '/' : '~';
      ++i;
    } else {
      p += path_[i];
    }
  }
  return sh_->source + ": " + sh_->prefix + (p.empty() ? key : (key.empty() ? p : p + "." + key));
}

void ConfigReader::fail(const std::string& key, const std::string& what) const { throw UsageError(where(key) + " " + what); }

nlohmann::json& ConfigReader::eff_node() const { return sh_->effective[nlohmann::json::json_pointer(path_)]; }

const nlohmann::json* ConfigReader::get(const std::string& key) {
  read_.push_back(key);
  auto it = obj_->find(key);
  if (it == obj_->end() || it->is_null()) return nullptr;
  return &*it;
}

void ConfigReader::record(const std::string& key, const nlohmann::json& value, const std::string& type, const std::string& help) {
  eff_node()[key] = value;
  std::string p = where(key);
  p = p.substr(sh_->source.size() + 2 + sh_->prefix.size());
  sh_->help.push_back(p + " (" + type + ", default " + value.dump() + ")" + (help.empty() ? "" : ": " + help));
}

double ConfigReader::number(const std::string& key, double def, Range r, const std::string& help) {
  const auto* v = get(key);
  double x = def;
  if (v) {
    if (!v->is_number()) fail(key, "must be a number, got " + v->dump());
    x = v->get<double>();
    if (!r.contains(x)) fail(key, "= " + fmt_num(x) + " is out of range " + r.str());
  }
  record(key, x, "number in " + r.str(), help);
  return x;
}

double ConfigReader::required_number(const std::string& key, Range r, const std::string& help) {
  if (!has(key)) fail(key, "is required (a number in " + r.str() + ")");
  return number(key, 0, r, help);
}

long ConfigReader::integer(const std::string& key, long def, long lo, long hi, const std::string& help) {
  const auto* v = get(key);
  long x = def;
  if (v) {
    if (!v->is_number_integer()) fail(key, "must be an integer, got " + v->dump());
    x = v->get<long>();
    if (x < lo || x > hi) fail(key, "= " + std::to_string(x) + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  record(key, x, "integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", help);
  return x;
}

bool ConfigReader::boolean(const std::string& key, bool def, const std::string& help) {
  const auto* v = get(key);
  bool x = def;
  if (v) {
    if (!v->is_boolean()) fail(key, "must be true or false, got " + v->dump());
    x = v->get<bool>();
  }
  record(key, x, "boolean", help);
  return x;
}

std::string ConfigReader::choice(const std::string& key, const std::string& def, const std::vector<std::string>& choices,
                                 const std::string& help) {
  const auto* v = get(key);
  std::string x = def;
  if (v) {
    if (!v->is_string()) fail(key, "must be a string, got " + v->dump());
    x = v->get<std::string>();
    if (std::find(choices.begin(), choices.end(), x) == choices.end())
      fail(key, "= \"" + x + "\" is not known (known: " + join(choices, ", ") + ")");
  }
  record(key, x, "one of " + join(choices, "|"), help);
  return x;
}

std::string ConfigReader::text(const std::string& key, const std::string& def, const std::string& help) {
  const auto* v = get(key);
  std::string x = def;
  if (v) {
    if (!v->is_string()) fail(key, "must be a string, got " + v->dump());
    x = v->get<std::string>();
  }
  record(key, x, "string", help);
  return x;
}

std::string ConfigReader::required_text(const std::string& key, const std::string& help) {
  if (!has(key)) fail(key, "is required (a string)");
  return text(key, "", help);
}

std::vector<double> ConfigReader::numbers(const std::string& key, const std::vector<double>& def, std::size_t n, Range r,
                                          const std::string& help) {
  const auto* v = get(key);
  std::vector<double> x = def;
  if (v) {
    if (!v->is_array()) fail(key, "must be an array of numbers, got " + v->dump());
    if (n && v->size() != n) fail(key, "must have " + std::to_string(n) + " numbers, got " + std::to_string(v->size()));
    x.clear();
    for (const auto& e : *v) {
      if (!e.is_number()) fail(key, "must contain numbers only, got " + e.dump());
      const double d = e.get<double>();
      if (!r.contains(d)) fail(key, "contains " + fmt_num(d) + ", out of range " + r.str());
      x.push_back(d);
    }
  }
  record(key, x, "array of numbers in " + r.str(), help);
  return x;
}

std::vector<long> ConfigReader::integers(const std::string& key, const std::vector<long>& def, long lo, long hi, const std::string& help) {
  const auto* v = get(key);
  std::vector<long> x = def;
  if (v) {
    if (!v->is_array()) fail(key, "must be an array of integers, got " + v->dump());
    x.clear();
    for (const auto& e : *v) {
      if (!e.is_number_integer()) fail(key, "must contain integers only, got " + e.dump());
      const long d = e.get<long>();
      if (d < lo || d > hi) fail(key, "contains " + std::to_string(d) + ", out of range");
      x.push_back(d);
    }
  }
  record(key, x, "array of integers", help);
  return x;
}

bool ConfigReader::has(const std::string& key) const {
  auto it = obj_->find(key);
  return it != obj_->end() && !it->is_null();
}

ConfigReader ConfigReader::child(const std::string& key, bool required) {
  const auto* v = get(key);
  if (!v && required) fail(key, "is required (an object)");
  if (v && !v->is_object()) fail(key, "must be an object, got " + v->dump());
  eff_node()[key] = nlohmann::json::object();
  return ConfigReader(v, sh_, path_ + "/" + pointer_token(key));
}

std::vector<ConfigReader> ConfigReader::children(const std::string& key, bool required) {
  const auto* v = get(key);
  if (!v && required) fail(key, "is required (an array of objects)");
  std::vector<ConfigReader> out;
  eff_node()[key] = nlohmann::json::array();
  if (!v) return out;
  if (!v->is_array()) fail(key, "must be an array of objects, got " + v->dump());
  for (std::size_t i = 0; i < v->size(); ++i) {
    if (!(*v)[i].is_object()) fail(key + "[" + std::to_string(i) + "]", "must be an object");
    eff_node()[key].push_back(nlohmann::json::object());
    out.push_back(ConfigReader(&(*v)[i], sh_, path_ + "/" + pointer_token(key) + "/" + std::to_string(i)));
  }
  return out;
}

std::vector<std::string> ConfigReader::keys() const {
  std::vector<std::string> k;
  for (auto it = obj_->begin(); it != obj_->end(); ++it) k.push_back(it.key());
  return k;
}

void ConfigReader::finish() const {
  for (auto it = obj_->begin(); it != obj_->end(); ++it) {
    if (std::find(read_.begin(), read_.end(), it.key()) == read_.end()) {
      std::vector<std::string> known = read_;
      std::sort(known.begin(), known.end());
      known.erase(std::unique(known.begin(), known.end()), known.end());
      fail(it.key(), "is not a known key (known here: " + (known.empty() ? "none" : join(known, ", ")) + ")");
    }
  }
}

const nlohmann::json& ConfigReader::effective() const { return sh_->effective; }
std::vector<std::string> ConfigReader::help_lines() const { return sh_->help; }

nlohmann::json read_json_file(const std::string& path) {
  if (!std::filesystem::exists(path)) throw InputError(path + ": no such file");
  std::ifstream f(path);
  if (!f) throw InputError(path + ": cannot open the file");
  try {
    return nlohmann::json::parse(f, nullptr, true, /*ignore_comments=*/true);
  } catch (const nlohmann::json::exception& e) {  // syntax errors, and numbers beyond double (1e999)
    throw UsageError(path + ": not valid JSON (" + std::string(e.what()) + ")");
  }
}

}  // namespace lungmps
