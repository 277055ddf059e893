#pragma once
// Small SVG plots (lines, histograms, coloured scatter) for the reports, with round ticks
// (ticks.hpp) and legends that show what is drawn; each written as SVG and rendered in process
// to PNG (librsvg and cairo).
#include <string>
#include <vector>

namespace lungmps {

struct Series {
  std::string label;
  std::vector<double> x, y;
  std::string colour = "#1f77b4";
  bool dashed = false;
  bool points = false;
  std::vector<std::string> point_labels;  // when given: each point drawn and labelled
};

std::string line_plot_svg(const std::string& title, const std::string& xlabel, const std::string& ylabel,
                          const std::vector<Series>& series);
std::string histogram_svg(const std::string& title, const std::string& xlabel, const std::vector<double>& values, int bins,
                          const std::vector<std::pair<std::string, double>>& marks = {});
// Points coloured by value (a blue-white-red map), equal axis scales.
std::string scatter_colour_svg(const std::string& title, const std::string& xlabel, const std::string& ylabel, const std::vector<double>& x,
                               const std::vector<double>& y, const std::vector<double>& v, const std::string& value_label);
// Writes DIR/name.svg and DIR/name.png (throws InputError where the PNG cannot be made); returns the files written.
std::vector<std::string> write_plot(const std::string& dir, const std::string& name, const std::string& svg);

}  // namespace lungmps
