// The plots a reader trusts at a glance: round ticks (1-2-5 steps), the legend drawing what the plot
// draws, the PNG rendered in process and readable by VTK's PNG reader; and the annotated overview.
#include <gtest/gtest.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPNGReader.h>

#include <cmath>
#include <regex>
#include <set>

#include "pipeline/report/png.hpp"
#include "pipeline/report/svg_plot.hpp"
#include "pipeline/report/ticks.hpp"
#include "test_env.hpp"

using namespace lungmps;

namespace {

// Is v a whole multiple of a step 1, 2 or 5 x 10^k?
bool round_step(double step) {
  const double p = std::pow(10.0, std::floor(std::log10(step) + 1e-9));
  const double m = step / p;
  return std::fabs(m - 1) < 1e-9 || std::fabs(m - 2) < 1e-9 || std::fabs(m - 5) < 1e-9;
}

}  // namespace

// Ticks over ranges a run gives (a time axis from -0.065 to 1.3 s, a displacement from -21.23 to
// 4.7 mm): steps of 1, 2 or 5 times a power of ten, ticks on whole steps covering the range, labels
// with the step's decimals.
TEST(Plots, TicksAreRoundAndCoverTheRange) {
  for (auto [lo, hi] : {std::pair{-0.065, 1.3}, {-21.23, 4.7}, {0.0, 2115.0}, {3.3, 3.3}, {-1e-4, 7e-4}}) {
    const auto t = round_ticks(lo, hi);
    EXPECT_TRUE(round_step(t.step)) << lo << ".." << hi << ": step " << t.step;
    EXPECT_LE(t.lo, lo);
    EXPECT_GE(t.hi, hi);
    EXPECT_GE(t.at.size(), 3u);
    EXPECT_LE(t.at.size(), 12u);
    for (double v : t.at) EXPECT_NEAR(v / t.step, std::round(v / t.step), 1e-9) << v;
  }
  const auto t = round_ticks(-0.065, 1.3);
  EXPECT_EQ(t.label(0.4), "0.4");
  EXPECT_EQ(round_ticks(-21.23, 4.7).label(-10), "-10");
}

// A line plot of a run's time axis: every tick label of the SVG is a round number, the series drawn
// as dots has a dot in the legend (not a dashed line), and the PNG comes out 720 x 480, readable by VTK.
TEST(Plots, ALinePlotHasRoundTicksADotLegendAndAReadablePng) {
  Series line{"tumor SI", {-0.065, 0.2, 0.6, 1.3}, {0, -6.5, -15.2, -21.23}, "#d62728", false, false, {}};
  Series dots{"end CT SI", {1.3}, {-20.1}, "#d62728", true, true, {}};
  const std::string svg = line_plot_svg("tumor", "time (s)", "centroid displacement (mm)", {line, dots});
  const std::regex label(R"re(text-anchor="(?:middle|end)">(-?[0-9.]+)</text>)re");
  std::set<double> values;
  for (std::sregex_iterator it(svg.begin(), svg.end(), label), e; it != e; ++it) values.insert(std::stod((*it)[1]));
  ASSERT_GE(values.size(), 6u) << svg;
  for (double v : values) EXPECT_LE(std::fabs(v * 10 - std::round(v * 10)), 1e-9) << "tick " << v << " is not round";
  const std::regex legend_dot("<circle cx=\"[0-9.]+\" cy=\"[0-9.]+\" r=\"3.5\" fill=\"#d62728\"/><text[^>]*>end CT SI</text>");
  EXPECT_TRUE(std::regex_search(svg, legend_dot)) << "the end CT's legend entry is not a dot:\n" << svg;
  const auto dir = test::scratch("plots");
  const auto files = write_plot(dir.string(), "trajectory", svg);
  ASSERT_EQ(files.size(), 2u);
  vtkNew<vtkPNGReader> r;
  r->SetFileName((dir / "trajectory.png").string().c_str());
  r->Update();
  int dims[3];
  r->GetOutput()->GetDimensions(dims);
  EXPECT_EQ(dims[0], 720);
  EXPECT_EQ(dims[1], 480);
  std::filesystem::remove_all(dir);
}

// The overview montage is annotated: a strip above and below the panels, scaled up to 960 pixels or
// more across, the titles and letters drawn in light pixels (where the raw montage was black).
TEST(Plots, TheOverviewIsAnnotatedAndScaledUp) {
  ImageGrid g;
  g.size = {60, 50, 40};
  g.spacing = {2, 2, 2};
  CtVolume ct(g, -1000);
  LabelVolume lab(g);
  for (std::size_t k = 10; k < 30; ++k)
    for (std::size_t j = 10; j < 40; ++j)
      for (std::size_t i = 5; i < 25; ++i) lab.at(i, j, k) = 1, ct.at(i, j, k) = -850;
  const auto img = ct_label_montage(&ct, &lab, g.to_physical(15, 25, 20), 2.0);
  EXPECT_GE(img.width, 960);
  // Light text in the title strip (the top 28 rows) and the legend strip (the bottom 34).
  auto light = [&](int y0, int y1) {
    std::size_t n = 0;
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < img.width; ++x) n += img.rgb[(std::size_t(y) * std::size_t(img.width) + std::size_t(x)) * 3] > 128;
    return n;
  };
  EXPECT_GT(light(0, 28), 200u);
  EXPECT_GT(light(img.height - 34, img.height), 200u);
  const auto dir = test::scratch("overview");
  write_png((dir / "overview.png").string(), img);
  vtkNew<vtkPNGReader> r;
  r->SetFileName((dir / "overview.png").string().c_str());
  r->Update();
  int dims[3];
  r->GetOutput()->GetDimensions(dims);
  EXPECT_EQ(dims[0], img.width);
  EXPECT_EQ(dims[1], img.height);
  std::filesystem::remove_all(dir);
}
