#include <gtest/gtest.h>

#include "particles/config.hpp"
#include "particles/error.hpp"

using namespace lungmps;
using nlohmann::json;

namespace {
std::string usage_message(const std::function<void()>& f) {
  try {
    f();
  } catch (const UsageError& e) { return e.what(); }
  return "";
}
}  // namespace

TEST(Config, DefaultsAreRecordedAsEffective) {
  json doc = json::object();
  ConfigReader r(doc, "p.json");
  EXPECT_DOUBLE_EQ(r.number("youngs_modulus_pa", 780, Range::positive()), 780);
  EXPECT_EQ(r.choice("integrator", "rk4", {"rk4", "relax"}), "rk4");
  r.finish();
  EXPECT_DOUBLE_EQ(r.effective()["youngs_modulus_pa"].get<double>(), 780);
  EXPECT_EQ(r.effective()["integrator"], "rk4");
}

TEST(Config, OutOfRangeNamesKeyAndRange) {
  json doc = {{"materials", {{"lung", {{"poisson_ratio", 0.5}}}}}};
  ConfigReader r(doc, "scene.json");
  auto m = r.child("materials").child("lung");
  const auto msg = usage_message([&] { m.number("poisson_ratio", 0.3, Range::half_open(-1, 0.5)); });
  EXPECT_NE(msg.find("scene.json: materials.lung.poisson_ratio"), std::string::npos) << msg;
  EXPECT_NE(msg.find("[-1, 0.5)"), std::string::npos) << msg;
}

TEST(Config, UnknownKeyIsRejectedWithKnownList) {
  json doc = {{"youngs_modulus_pa", 780}, {"youngs_modulus", 5}};
  ConfigReader r(doc, "p.json");
  r.number("youngs_modulus_pa", 1, Range::positive());
  const auto msg = usage_message([&] { r.finish(); });
  EXPECT_NE(msg.find("youngs_modulus "), std::string::npos) << msg;
  EXPECT_NE(msg.find("known here: youngs_modulus_pa"), std::string::npos) << msg;
}

TEST(Config, WrongTypeIsRejected) {
  json doc = {{"steps", "ten"}, {"flag", 1}};
  ConfigReader r(doc, "p.json");
  EXPECT_NE(usage_message([&] { r.integer("steps", 1, 0, 10); }).find("must be an integer"), std::string::npos);
  EXPECT_NE(usage_message([&] { r.boolean("flag", false); }).find("true or false"), std::string::npos);
}

TEST(Config, ChildrenArraysAndEffectiveNesting) {
  json doc = {{"loads", json::array({{{"type", "body_force"}, {"g_m_s2", 9.81}}})}};
  ConfigReader r(doc, "s.json");
  auto loads = r.children("loads");
  ASSERT_EQ(loads.size(), 1u);
  EXPECT_EQ(loads[0].required_text("type"), "body_force");
  EXPECT_DOUBLE_EQ(loads[0].number("g_m_s2", 0, Range::any()), 9.81);
  EXPECT_DOUBLE_EQ(loads[0].number("ramp_s", 0.5, Range::non_negative()), 0.5);
  loads[0].finish();
  r.finish();
  EXPECT_DOUBLE_EQ(r.effective()["loads"][0]["ramp_s"].get<double>(), 0.5);
}

TEST(Config, RangeKinds) {
  EXPECT_TRUE(Range::half_open(-1, 0.5).contains(0.499));
  EXPECT_FALSE(Range::half_open(-1, 0.5).contains(0.5));
  EXPECT_FALSE(Range::positive().contains(0.0));
  EXPECT_FALSE(Range::any().contains(std::nan("")));
}

// A name chosen by the user (a material) may hold '/' or '~': the effective document keeps it, and
// messages name it as written (make fuzz found a '~' that broke the JSON pointer of the path).
TEST(Config, KeysWithSlashAndTildeAreKeptAndNamed) {
  json doc = {{"materials", {{"lung/left~1", {{"poisson_ratio", 0.7}}}, {"a~b", {{"poisson_ratio", 0.3}}}}}};
  ConfigReader r(doc, "scene.json");
  auto ms = r.child("materials");
  auto ab = ms.child("a~b");
  EXPECT_DOUBLE_EQ(ab.number("poisson_ratio", 0.3, Range::half_open(-1, 0.5)), 0.3);
  auto m = ms.child("lung/left~1");
  const auto msg = usage_message([&] { m.number("poisson_ratio", 0.3, Range::half_open(-1, 0.5)); });
  EXPECT_NE(msg.find("scene.json: materials.lung/left~1.poisson_ratio"), std::string::npos) << msg;
  EXPECT_DOUBLE_EQ(r.effective()["materials"]["a~b"]["poisson_ratio"].get<double>(), 0.3);
}
