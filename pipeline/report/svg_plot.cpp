#include "pipeline/report/svg_plot.hpp"

#include <cairo.h>
#include <librsvg/rsvg.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <tuple>
#include <unordered_set>

#include "particles/error.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/report/ticks.hpp"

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

// The axes' round ticks over a data range, the frame on them.
struct Axes {
  Ticks tx, ty;
  Frame f;
};
Axes round_axes(double x0, double x1, double y0, double y1) {
  Axes a;
  a.tx = round_ticks(x0, x1);
  a.ty = round_ticks(y0, y1);
  a.f = {a.tx.lo, a.tx.hi, a.ty.lo, a.ty.hi};
  return a;
}

std::string axes(const Axes& a, const std::string& title, const std::string& xl, const std::string& yl) {
  const Frame& f = a.f;
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H
    << "\" font-family=\"sans-serif\" font-size=\"13\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << W / 2 << "\" y=\"28\" text-anchor=\"middle\" font-size=\"16\">" << esc(title) << "</text>\n";
  for (double xv : a.tx.at)
    s << "<line x1=\"" << f.X(xv) << "\" y1=\"" << T << "\" x2=\"" << f.X(xv) << "\" y2=\"" << H - B << "\" stroke=\"#e4e4e4\"/>";
  for (double yv : a.ty.at)
    s << "<line x1=\"" << L << "\" y1=\"" << f.Y(yv) << "\" x2=\"" << W - R << "\" y2=\"" << f.Y(yv) << "\" stroke=\"#e4e4e4\"/>";
  s << "\n<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << W - L - R << "\" height=\"" << H - T - B
    << "\" fill=\"none\" stroke=\"black\"/>\n";
  for (double xv : a.tx.at) {
    s << "<line x1=\"" << f.X(xv) << "\" y1=\"" << H - B << "\" x2=\"" << f.X(xv) << "\" y2=\"" << H - B + 5 << "\" stroke=\"black\"/>";
    s << "<text x=\"" << f.X(xv) << "\" y=\"" << H - B + 20 << "\" text-anchor=\"middle\">" << a.tx.label(xv) << "</text>\n";
  }
  for (double yv : a.ty.at) {
    s << "<line x1=\"" << L - 5 << "\" y1=\"" << f.Y(yv) << "\" x2=\"" << L << "\" y2=\"" << f.Y(yv) << "\" stroke=\"black\"/>";
    s << "<text x=\"" << L - 8 << "\" y=\"" << f.Y(yv) + 4 << "\" text-anchor=\"end\">" << a.ty.label(yv) << "</text>\n";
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
  const Axes ax = round_axes(f.x0, f.x1, f.y0, f.y1);
  f = ax.f;
  std::ostringstream o;
  o << axes(ax, title, xl, yl);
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
    if (s.points) o << "<circle cx=\"" << W - R + 22 << "\" cy=\"" << ly << "\" r=\"3.5\" fill=\"" << s.colour << "\"/>";  // drawn as dots
    else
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
  Axes ax;
  ax.tx = round_ticks(lo, hi);
  ax.ty = round_ticks(0, double(cmax) * 1.05);
  if (ax.ty.step < 1) ax.ty = round_ticks(0, std::max(5.0, double(cmax) * 1.05));  // whole counts
  ax.f = {ax.tx.lo, ax.tx.hi, 0, ax.ty.hi};
  const Frame& f = ax.f;
  std::ostringstream o;
  o << axes(ax, title, xl, "count");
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
  {
    const Axes a0 = round_axes(f.x0, f.x1, f.y0, f.y1);
    f = a0.f;
  }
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
  // The ticks of the widened ranges, kept inside them (the frame stays the equal-scale one).
  Axes ax;
  ax.f = f;
  for (auto [t, lo, hi] : {std::tuple<Ticks*, double, double>{&ax.tx, f.x0, f.x1}, {&ax.ty, f.y0, f.y1}}) {
    *t = round_ticks(lo, hi);
    std::vector<double> inside;
    for (double v0 : t->at)
      if (v0 >= lo - 1e-9 * (hi - lo) && v0 <= hi + 1e-9 * (hi - lo)) inside.push_back(v0);
    t->at = inside;
  }
  std::ostringstream o;
  o << axes(ax, title, xl, yl);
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
  // The colour bar: round values from +vmax down to -vmax.
  const Ticks cb = round_ticks(-vmax, vmax, 8);
  const double bar_h = 270, y_of = bar_h / (cb.hi - cb.lo);
  for (int k = 0; k < 54; ++k) {
    const double a = cb.hi - (k + 0.5) * (cb.hi - cb.lo) / 54;
    o << "<rect x=\"" << W - R + 20 << "\" y=\"" << T + 20 + k * bar_h / 54 << "\" width=\"20\" height=\"" << bar_h / 54 + 0.5
      << "\" fill=\"" << colour(a) << "\"/>";
  }
  for (double a : cb.at)
    o << "<line x1=\"" << W - R + 40 << "\" y1=\"" << T + 20 + (cb.hi - a) * y_of << "\" x2=\"" << W - R + 44 << "\" y2=\""
      << T + 20 + (cb.hi - a) * y_of << "\" stroke=\"black\"/><text x=\"" << W - R + 47 << "\" y=\"" << T + 24 + (cb.hi - a) * y_of << "\">"
      << cb.label(a) << "</text>";
  o << "<text x=\"" << W - R + 20 << "\" y=\"" << T + 10 << "\">" << esc(vl) << "</text>\n</svg>\n";
  return o.str();
}

std::vector<std::string> write_plot(const std::string& dir, const std::string& name, const std::string& svg) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  const fs::path s = fs::path(dir) / (name + ".svg"), p = fs::path(dir) / (name + ".png");
  write_text_atomic(s, svg);
  out.push_back(name + ".svg");
  // The PNG rendered in process from the same SVG (librsvg onto a cairo surface).
  GError* err = nullptr;
  RsvgHandle* h = rsvg_handle_new_from_data(reinterpret_cast<const guint8*>(svg.data()), gsize(svg.size()), &err);
  if (!h) {
    const std::string why = err ? err->message : "unknown";
    if (err) g_error_free(err);
    throw InputError(s.string() + ": the plot cannot be rendered (" + why + ")");
  }
  gdouble w = 0, hh = 0;
  if (!rsvg_handle_get_intrinsic_size_in_pixels(h, &w, &hh)) w = W, hh = H;
  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, int(std::ceil(w)), int(std::ceil(hh)));
  cairo_t* cr = cairo_create(surf);
  const RsvgRectangle viewport{0, 0, w, hh};
  const bool drawn = rsvg_handle_render_document(h, cr, &viewport, &err);
  cairo_destroy(cr);
  g_object_unref(h);
  if (!drawn) {
    cairo_surface_destroy(surf);
    const std::string why = err ? err->message : "unknown";
    if (err) g_error_free(err);
    throw InputError(s.string() + ": the plot cannot be rendered (" + why + ")");
  }
  AtomicFile f(p);
  const auto st = cairo_surface_write_to_png(surf, f.tmp().c_str());
  cairo_surface_destroy(surf);
  if (st != CAIRO_STATUS_SUCCESS) throw InputError(p.string() + ": cannot write (" + cairo_status_to_string(st) + ")");
  f.commit();
  out.push_back(name + ".png");
  return out;
}

}  // namespace lungmps
