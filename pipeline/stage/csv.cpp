#include "pipeline/stage/csv.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "particles/error.hpp"

namespace lungmps {

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  std::stringstream ss(line);
  while (std::getline(ss, cur, ',')) {
    const auto a = cur.find_first_not_of(" \t\r");
    const auto b = cur.find_last_not_of(" \t\r");
    out.push_back(a == std::string::npos ? "" : cur.substr(a, b - a + 1));
  }
  return out;
}

namespace {

bool to_number(const std::string& s, double* d) {
  if (s.empty()) return false;
  char* end = nullptr;
  *d = std::strtod(s.c_str(), &end);
  return end && *end == '\0';
}

template <typename Row>
void read_rows(const std::string& path, Row&& row, bool allow_empty = false) {
  std::ifstream f(path);
  if (!f) throw InputError(path + ": cannot open the file");
  std::string line;
  int ln = 0;
  bool any = false;
  int header = 0;
  while (std::getline(f, line)) {
    ++ln;
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    auto fields = split_csv_line(line);
    if (!row(fields, ln, !any && header == 0)) {
      header = ln;
      continue;
    }
    any = true;
  }
  if (!any && !allow_empty)
    throw InputError(path + ": no data rows" + (header ? " (line " + std::to_string(header) + " was read as a header)" : std::string()));
}

Vec3d vec_at(const std::string& path, int ln, const std::vector<std::string>& f, std::size_t at) {
  Vec3d v;
  for (int a = 0; a < 3; ++a) {
    if (!to_number(f[at + std::size_t(a)], &v[std::size_t(a)]) || !std::isfinite(v[std::size_t(a)]))
      throw InputError(path + ":" + std::to_string(ln) + ": '" + f[at + std::size_t(a)] + "' is not a finite number");
  }
  return v;
}

}  // namespace

std::vector<NamedPoint> read_points_csv(const std::string& path) {
  std::vector<NamedPoint> pts;
  read_rows(path, [&](const std::vector<std::string>& f, int ln, bool first) {
    double d;
    if (f.size() != 4)
      throw InputError(path + ":" + std::to_string(ln) + ": expected 4 fields name,x_mm,y_mm,z_mm, got " + std::to_string(f.size()));
    if (first && !to_number(f[1], &d)) return false;  // header
    pts.push_back({f[0], vec_at(path, ln, f, 1)});
    return true;
  });
  return pts;
}

MarkerSeries read_marker_series_csv(const std::string& path, std::size_t value_column, bool allow_empty) {
  MarkerSeries out;
  read_rows(
      path,
      [&](const std::vector<std::string>& f, int ln, bool first) {
        double t;
        if (first && (f.empty() || !to_number(f[0], &t))) return false;  // header
        if (f.size() < value_column + 3)
          throw InputError(path + ":" + std::to_string(ln) + ": expected at least " + std::to_string(value_column + 3) + " fields, got " +
                           std::to_string(f.size()));
        if (!to_number(f[0], &t) || !std::isfinite(t))
          throw InputError(path + ":" + std::to_string(ln) + ": time '" + f[0] + "' is not a finite number");
        if (f[1].empty()) throw InputError(path + ":" + std::to_string(ln) + ": the marker name is empty");
        const Vec3d v = vec_at(path, ln, f, value_column);
        out[f[1]].push_back({t, v[0], v[1], v[2]});
        return true;
      },
      allow_empty);
  return out;
}

std::vector<PointPair> read_point_pairs_csv(const std::string& path) {
  std::vector<PointPair> out;
  read_rows(path, [&](const std::vector<std::string>& f, int ln, bool first) {
    double d;
    if (f.size() == 6) {
      if (first && !to_number(f[0], &d)) return false;
      out.push_back({"p" + std::to_string(out.size() + 1), vec_at(path, ln, f, 0), vec_at(path, ln, f, 3)});
      return true;
    }
    if (f.size() != 7)
      throw InputError(path + ":" + std::to_string(ln) + ": expected name,x0,y0,z0,x1,y1,z1 (7 fields), got " + std::to_string(f.size()));
    if (first && !to_number(f[1], &d)) return false;
    out.push_back({f[0], vec_at(path, ln, f, 1), vec_at(path, ln, f, 4)});
    return true;
  });
  return out;
}

std::vector<PointPair> read_dirlab_pairs(const std::string& start_path, const std::string& end_path) {
  auto read = [](const std::string& path) {
    std::ifstream f(path);
    if (!f) throw InputError(path + ": cannot open the landmark file");
    std::vector<Vec3d> pts;
    std::string line;
    int ln = 0;
    while (std::getline(f, line)) {
      ++ln;
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      std::istringstream in(line);
      Vec3d p;
      std::string rest;
      if (!(in >> p[0] >> p[1] >> p[2]) || (in >> rest))
        throw InputError(path + ":" + std::to_string(ln) + ": expected three numbers \"x y z\" (1-based voxel indices)");
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(p[std::size_t(a)]) || p[std::size_t(a)] < 1)
          throw InputError(path + ":" + std::to_string(ln) + ": index " + std::to_string(p[std::size_t(a)]) +
                           " is below 1 (the files are 1-based)");
        p[std::size_t(a)] -= 1;
      }
      pts.push_back(p);
    }
    if (pts.empty()) throw InputError(path + ": no landmark");
    return pts;
  };
  const auto a = read(start_path), b = read(end_path);
  if (a.size() != b.size())
    throw InputError(end_path + ": " + std::to_string(b.size()) + " landmarks where " + start_path + " has " + std::to_string(a.size()));
  std::vector<PointPair> out;
  for (std::size_t k = 0; k < a.size(); ++k) {
    char name[24];  // "p" and up to 20 digits
    std::snprintf(name, sizeof name, "p%03zu", k + 1);
    out.push_back({name, a[k], b[k]});
  }
  return out;
}

std::string point_pairs_csv(const std::vector<PointPair>& pairs) {
  std::string s = "name,x0_mm,y0_mm,z0_mm,x1_mm,y1_mm,z1_mm\n";
  char buf[256];
  for (const auto& p : pairs) {
    std::snprintf(buf, sizeof buf, "%s,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", p.name.c_str(), p.a[0], p.a[1], p.a[2], p.b[0], p.b[1], p.b[2]);
    s += buf;
  }
  return s;
}

}  // namespace lungmps
