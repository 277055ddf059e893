#include "pipeline/svg_plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <unordered_set>

#include "pipeline/atomic_file.hpp"

namespace lungmps {

namespace {

constexpr double W = 720, H = 480, L = 80, R = 160, T = 50, B = 60;

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else o += c;
  }
  return o;
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

struct Frame {
  double x0, x1, y0, y1;
  double X(double x) const { return L + (x - x0) / (x1 - x0) * (W - L - R); }
  double Y(double y) const { return H - B - (y - y0) / (y1 - y0) * (H - T - B); }
};

void nice(double& lo, double& hi) {
  if (!(hi > lo)) {
    lo -= 1;
    hi += 1;
  }
  const double pad = 0.05 * (hi - lo);
  lo -= pad;
  hi += pad;
}

std::string axes(const Frame& f, const std::string& title, const std::string& xl, const std::string& yl) {
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H
    << "\" font-family=\"sans-serif\" font-size=\"13\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << W / 2 << "\" y=\"28\" text-anchor=\"middle\" font-size=\"16\">" << esc(title) << "</text>\n";
  s << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << W - L - R << "\" height=\"" << H - T - B
    << "\" fill=\"none\" stroke=\"black\"/>\n";
  for (int k = 0; k <= 5; ++k) {
    const double xv = f.x0 + k * (f.x1 - f.x0) / 5, yv = f.y0 + k * (f.y1 - f.y0) / 5;
    s << "<line x1=\"" << f.X(xv) << "\" y1=\"" << H - B << "\" x2=\"" << f.X(xv) << "\" y2=\"" << H - B + 5 << "\" stroke=\"black\"/>";
    s << "<text x=\"" << f.X(xv) << "\" y=\"" << H - B + 20 << "\" text-anchor=\"middle\">" << num(xv) << "</text>\n";
    s << "<line x1=\"" << L - 5 << "\" y1=\"" << f.Y(yv) << "\" x2=\"" << L << "\" y2=\"" << f.Y(yv) << "\" stroke=\"black\"/>";
    s << "<text x=\"" << L - 8 << "\" y=\"" << f.Y(yv) + 4 << "\" text-anchor=\"end\">" << num(yv) << "</text>\n";
  }
  s << "<text x=\"" << (L + W - R) / 2 << "\" y=\"" << H - 15 << "\" text-anchor=\"middle\">" << esc(xl) << "</text>\n";
  s << "<text x=\"20\" y=\"" << (T + H - B) / 2 << "\" text-anchor=\"middle\" transform=\"rotate(-90 20 " << (T + H - B) / 2 << ")\">"
    << esc(yl) << "</text>\n";
  return s.str();
}

}  // namespace

std::string line_plot_svg(const std::string& title, const std::string& xl, const std::string& yl, const std::vector<Series>& series) {
  Frame f{1e300, -1e300, 1e300, -1e300};
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      f.x0 = std::min(f.x0, s.x[i]);
      f.x1 = std::max(f.x1, s.x[i]);
      f.y0 = std::min(f.y0, s.y[i]);
      f.y1 = std::max(f.y1, s.y[i]);
    }
  if (f.x0 > f.x1) f = {0, 1, 0, 1};
  nice(f.x0, f.x1);
  nice(f.y0, f.y1);
  std::ostringstream o;
  o << axes(f, title, xl, yl);
  int row = 0;
  for (const auto& s : series) {
    if (s.points) {
      // A cloud of many points: small translucent dots, so that where they crowd still shows.
      const bool cloud = s.x.size() > 200;
      for (std::size_t i = 0; i < s.x.size(); ++i)
        o << "<circle cx=\"" << f.X(s.x[i]) << "\" cy=\"" << f.Y(s.y[i]) << "\" r=\"" << (cloud ? "1.6" : "3") << "\" fill=\"" << s.colour
          << (cloud ? "\" fill-opacity=\"0.45" : "") << "\"/>";
    } else {
      o << "<polyline fill=\"none\" stroke=\"" << s.colour << "\" stroke-width=\"2\"" << (s.dashed ? " stroke-dasharray=\"6 4\"" : "")
        << " points=\"";
      for (std::size_t i = 0; i < s.x.size(); ++i) o << f.X(s.x[i]) << "," << f.Y(s.y[i]) << " ";
      o << "\"/>\n";
    }
    for (std::size_t i = 0; i < s.point_labels.size() && i < s.x.size(); ++i)
      o << "<circle cx=\"" << f.X(s.x[i]) << "\" cy=\"" << f.Y(s.y[i]) << "\" r=\"3.5\" fill=\"" << s.colour << "\"/><text x=\""
        << f.X(s.x[i]) + 6 << "\" y=\"" << f.Y(s.y[i]) - 6 << "\" font-size=\"11\" fill=\"" << s.colour << "\">" << esc(s.point_labels[i])
        << "</text>\n";
    if (s.label.empty()) continue;
    const double ly = T + 15 + 20 * row++;
    o << "<line x1=\"" << W - R + 10 << "\" y1=\"" << ly << "\" x2=\"" << W - R + 35 << "\" y2=\"" << ly << "\" stroke=\"" << s.colour
      << "\" stroke-width=\"2\"" << (s.dashed ? " stroke-dasharray=\"6 4\"" : "") << "/>";
    o << "<text x=\"" << W - R + 40 << "\" y=\"" << ly + 4 << "\">" << esc(s.label) << "</text>\n";
  }
  o << "</svg>\n";
  return o.str();
}

std::string histogram_svg(const std::string& title, const std::string& xl, const std::vector<double>& v, int bins,
                          const std::vector<std::pair<std::string, double>>& marks) {
  double lo = 0, hi = 1;
  if (!v.empty()) {
    lo = std::min(0.0, *std::min_element(v.begin(), v.end()));
    hi = *std::max_element(v.begin(), v.end());
    for (const auto& m : marks) hi = std::max(hi, m.second);
  }
  if (!(hi > lo)) hi = lo + 1;
  std::vector<int> c(std::size_t(bins), 0);
  for (double x : v) c[std::size_t(std::min(bins - 1, int((x - lo) / (hi - lo) * bins)))]++;
  const int cmax = std::max(1, *std::max_element(c.begin(), c.end()));
  Frame f{lo, hi, 0, double(cmax) * 1.1};
  std::ostringstream o;
  o << axes(f, title, xl, "count");
  for (int b = 0; b < bins; ++b) {
    const double x0 = lo + b * (hi - lo) / bins, x1 = lo + (b + 1) * (hi - lo) / bins;
    o << "<rect x=\"" << f.X(x0) << "\" y=\"" << f.Y(c[std::size_t(b)]) << "\" width=\"" << f.X(x1) - f.X(x0) - 1 << "\" height=\""
      << f.Y(0) - f.Y(c[std::size_t(b)]) << "\" fill=\"#4c72b0\"/>";
  }
  int row = 0;
  const char* cols[] = {"#d62728", "#2ca02c", "#ff7f0e", "#9467bd"};
  for (const auto& m : marks) {
    const char* col = cols[row % 4];
    o << "<line x1=\"" << f.X(m.second) << "\" y1=\"" << T << "\" x2=\"" << f.X(m.second) << "\" y2=\"" << H - B << "\" stroke=\"" << col
      << "\" stroke-width=\"2\" stroke-dasharray=\"5 3\"/>";
    o << "<text x=\"" << W - R + 10 << "\" y=\"" << T + 15 + 20 * row << "\" fill=\"" << col << "\">" << esc(m.first) << " "
      << num(m.second) << "</text>\n";
    ++row;
  }
  o << "</svg>\n";
  return o.str();
}

std::string scatter_colour_svg(const std::string& title, const std::string& xl, const std::string& yl, const std::vector<double>& x,
                               const std::vector<double>& y, const std::vector<double>& v, const std::string& vl) {
  Frame f{1e300, -1e300, 1e300, -1e300};
  for (std::size_t i = 0; i < x.size(); ++i) {
    f.x0 = std::min(f.x0, x[i]);
    f.x1 = std::max(f.x1, x[i]);
    f.y0 = std::min(f.y0, y[i]);
    f.y1 = std::max(f.y1, y[i]);
  }
  if (f.x0 > f.x1) f = {0, 1, 0, 1};
  nice(f.x0, f.x1);
  nice(f.y0, f.y1);
  // Equal scales: widen the narrower range.
  const double sx = (f.x1 - f.x0) / (W - L - R), sy = (f.y1 - f.y0) / (H - T - B);
  if (sx > sy) {
    const double c = 0.5 * (f.y0 + f.y1), h = 0.5 * sx * (H - T - B);
    f.y0 = c - h;
    f.y1 = c + h;
  } else {
    const double c = 0.5 * (f.x0 + f.x1), h = 0.5 * sy * (W - L - R);
    f.x0 = c - h;
    f.x1 = c + h;
  }
  double vmax = 1e-12;
  for (double a : v) vmax = std::max(vmax, std::fabs(a));
  auto colour = [&](double a) {
    const double t = std::clamp(a / vmax, -1.0, 1.0);
    int r, g, b;
    if (t < 0) {
      r = int(255 * (1 + t));
      g = int(255 * (1 + t));
      b = 255;
    } else {
      r = 255;
      g = int(255 * (1 - t));
      b = int(255 * (1 - t));
    }
    char c[16];
    std::snprintf(c, sizeof c, "#%02x%02x%02x", r, g, b);
    return std::string(c);
  };
  std::ostringstream o;
  o << axes(f, title, xl, yl);
  std::vector<std::size_t> order(x.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return std::fabs(v[a]) < std::fabs(v[b]); });
  // Larger |v| is drawn over smaller. A point whose pixel already holds the centre of one drawn
  // over it (dots are 4.4 pixels across) cannot show: left out (a lung surface's 40,000 vertices
  // in a coronal view: 2.4 -> 1.8 MB, and faster to render).
  std::vector<std::size_t> shown;
  {
    std::unordered_set<long> cells;
    for (auto it = order.rbegin(); it != order.rend(); ++it) {
      const long cx = long(std::floor(f.X(x[*it]))), cy = long(std::floor(f.Y(y[*it])));
      if (cells.insert(cx * 100000L + cy).second) shown.push_back(*it);
    }
    std::reverse(shown.begin(), shown.end());
  }
  for (auto i : shown) o << "<circle cx=\"" << f.X(x[i]) << "\" cy=\"" << f.Y(y[i]) << "\" r=\"2.2\" fill=\"" << colour(v[i]) << "\"/>";
  for (int k = 0; k <= 10; ++k) {
    const double a = vmax * (1 - k / 5.0);
    o << "<rect x=\"" << W - R + 20 << "\" y=\"" << T + 20 + k * 25 << "\" width=\"20\" height=\"25\" fill=\"" << colour(a) << "\"/>";
    o << "<text x=\"" << W - R + 45 << "\" y=\"" << T + 37 + k * 25 << "\">" << num(a) << "</text>";
  }
  o << "<text x=\"" << W - R + 20 << "\" y=\"" << T + 10 << "\">" << esc(vl) << "</text>\n</svg>\n";
  return o.str();
}

std::vector<std::string> write_plot(const std::string& dir, const std::string& name, const std::string& svg) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  const fs::path s = fs::path(dir) / (name + ".svg"), p = fs::path(dir) / (name + ".png");
  write_text_atomic(s, svg);
  out.push_back(name + ".svg");
  if (std::system("command -v rsvg-convert >/dev/null 2>&1") == 0) {
    AtomicFile f(p);
    const std::string cmd = "rsvg-convert -f png -o '" + f.tmp().string() + "' '" + s.string() + "' 2>/dev/null";
    if (std::system(cmd.c_str()) == 0) {
      f.commit();
      out.push_back(name + ".png");
    }
  }
  return out;
}

}  // namespace lungmps
