#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "particles/error.hpp"
#include "pipeline/atomic_file.hpp"
#include "pipeline/csv.hpp"
#include "pipeline/sha256.hpp"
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
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:2"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}
