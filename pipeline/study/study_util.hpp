#pragma once
// What lungmps-study's cases share (pipeline/study only): name lists, a summary's numbers by key
// path, CSV cells and the curves' colours.
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace lungmps::study {

using nlohmann::json;

inline std::vector<std::string> split_names(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string s;
  while (std::getline(ss, s, ',')) out.push_back(s);
  return out;
}

inline const char* const kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"};

// The value at a key path of a summary, or nullptr where the path does not exist.
inline const json* at_path(const json& j, std::initializer_list<const char*> path) {
  const json* p = &j;
  for (const char* k : path) {
    if (!p->is_object() || !p->contains(k)) return nullptr;
    p = &(*p)[k];
  }
  return p;
}

// The number at a key path (NaN where it is absent or not a number).
inline double num(const json& j, std::initializer_list<const char*> path) {
  const json* p = at_path(j, path);
  return p && p->is_number() ? p->get<double>() : std::nan("");
}

// The Euclidean length of a 3-vector at a key path (NaN where it is absent).
inline double norm3(const json& j, std::initializer_list<const char*> path) {
  const json* p = at_path(j, path);
  if (!p || !p->is_array() || p->size() != 3) return std::nan("");
  double s = 0;
  for (const auto& v : *p) s += v.get<double>() * v.get<double>();
  return std::sqrt(s);
}

// "%.3f", or empty for NaN (a CSV cell a spreadsheet reads as missing).
inline std::string cell(double v, const char* fmt = "%.3f") {
  if (std::isnan(v)) return "";
  char b[64];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}

}  // namespace lungmps::study
