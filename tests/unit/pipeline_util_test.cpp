#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "particles/error.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/sha256.hpp"
#include "pipeline/stage/stage.hpp"
#include "test_env.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(sha256_hex("", 0), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc", 3), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string m = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  EXPECT_EQ(sha256_hex(m.data(), m.size()), "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(AtomicFile, NothingVisibleUntilCommit) {
  const auto dir = test::scratch("atomic");
  {
    AtomicFile f(dir / "labels.nii.gz");
    EXPECT_EQ(f.tmp().filename().string().substr(f.tmp().filename().string().size() - 13), "labels.nii.gz");
    std::ofstream(f.tmp()) << "x";
    EXPECT_FALSE(fs::exists(dir / "labels.nii.gz"));
    // destroyed without commit: the temporary goes away
  }
  EXPECT_TRUE(fs::is_empty(dir));
  write_text_atomic(dir / "a.txt", "hello");
  std::ifstream in(dir / "a.txt");
  std::string s;
  in >> s;
  EXPECT_EQ(s, "hello");
  fs::remove_all(dir);
}

TEST(Csv, PointPairsRoundTripAndErrors) {
  const auto dir = test::scratch("csv");
  std::vector<PointPair> pp = {{"a", {1, 2, 3}, {4, 5, 6}}, {"b", {-1.5, 0, 2}, {0, 0, 0}}};
  write_text_atomic(dir / "p.csv", point_pairs_csv(pp));
  const auto back = read_point_pairs_csv((dir / "p.csv").string());
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].name, "b");
  EXPECT_DOUBLE_EQ(back[1].a[0], -1.5);
  write_text_atomic(dir / "bad.csv", "name,x,y,z\nm1,1,2,zz\n");
  try {
    read_points_csv((dir / "bad.csv").string());
    FAIL() << "no error";
  } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find("bad.csv:2"), std::string::npos) << e.what(); }
  fs::remove_all(dir);
}

// Typed stage options: a value of the wrong type or out of range is refused naming the option
// before the body runs; the effective options (defaults included) land in DIR/<stage>.params.json
// under "options", and that file given back as --params repeats them (the command line wins); a
// name the stage does not have is refused listing its options.
TEST(StageOptions, TypedCheckedRecordedAndRepeatedFromTheParamsFile) {
  const auto out = lungmps::test::scratch("stage-options");
  StageDef def;
  def.name = "probe";
  def.options = {StageOption::number("size-mm", "S", "a size", 5, Range::positive()),
                 StageOption::integer("count", "N", "a count", 3, 1, 10), StageOption::numbers("at", "X,Y,Z", "a point", 3, Range::any()),
                 StageOption::choice("rule", "R", "a rule", "centre", {"centre", "majority"}), StageOption::flag("loud", "say more")};
  nlohmann::json seen;
  def.run = [&](StageContext& ctx) {
    seen = {{"size", ctx.number("size-mm")},
            {"count", ctx.integer("count")},
            {"rule", ctx.text("rule")},
            {"loud", ctx.has("loud")},
            {"at", ctx.has("at") ? nlohmann::json(ctx.numbers("at")) : nlohmann::json(nullptr)}};
  };
  auto call = [&](std::vector<std::string> a) {
    a.insert(a.begin(), "lungmps-probe");
    std::vector<char*> argv;
    for (auto& s : a) argv.push_back(s.data());
    seen = nullptr;
    return run_stage(def, int(argv.size()), argv.data());
  };
  const std::string d1 = (out / "a").string(), d2 = (out / "b").string();
  ASSERT_EQ(call({"--size-mm", "7.5", "--at", "1,2,3", "--loud", "--out", d1}), 0);
  EXPECT_EQ(seen["size"], 7.5);
  EXPECT_EQ(seen["count"], 3);  // the default
  EXPECT_EQ(seen["at"], nlohmann::json({1.0, 2.0, 3.0}));
  EXPECT_EQ(seen["loud"], true);
  const auto params = nlohmann::json::parse(lungmps::test::slurp(out / "a/probe.params.json"));
  EXPECT_EQ(params["options"],
            nlohmann::json({{"size-mm", 7.5}, {"count", 3}, {"at", {1.0, 2.0, 3.0}}, {"rule", "centre"}, {"loud", true}}));
  // Given back: the same options; the command line overrides one of them.
  ASSERT_EQ(call({"--params", (out / "a/probe.params.json").string(), "--count", "4", "--out", d2}), 0);
  EXPECT_EQ(seen["size"], 7.5);
  EXPECT_EQ(seen["count"], 4);
  EXPECT_EQ(seen["loud"], true);
  // Refused before the body runs, with exit code 1 (usage).
  for (const auto& bad : std::vector<std::vector<std::string>>{
           {"--size-mm", "-1"}, {"--size-mm", "five"}, {"--count", "2.5"}, {"--count", "11"}, {"--at", "1,2"}, {"--rule", "mean"}}) {
    auto a = bad;
    a.push_back("--out");
    a.push_back((out / "bad").string());
    EXPECT_EQ(call(a), 1) << bad[0] << " " << bad[1];
    EXPECT_TRUE(seen.is_null()) << bad[0];
  }
  lungmps::test::write_file(out / "p.json", R"({"options": {"size": 2}})");
  EXPECT_EQ(call({"--params", (out / "p.json").string(), "--out", (out / "bad").string()}), 1);
  EXPECT_TRUE(seen.is_null());
  std::filesystem::remove_all(out);
}
