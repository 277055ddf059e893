// The fuzz entries in the normal build: every seed is accepted (the entries reach the readers'
// success paths), every input a fuzzer once crashed on (tests/fuzz/regressions/<target>/) and a
// fixed set of mutations of the seeds (truncations, flipped bytes) are refused with a lungmps
// error or accepted, never anything else.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "fuzz_entries.hpp"
#include "test_env.hpp"

namespace fs = std::filesystem;
using namespace lungmps;

namespace {
using test::slurp;
bool call(fuzz::Entry e, const std::string& s) { return e(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()); }
}  // namespace

TEST(FuzzEntries, SeedsAreAcceptedAndMutationsRefusedCleanly) {
  const auto dir = test::scratch("fuzzseeds");
  const int n = fuzz::write_seeds(dir.string());
  ASSERT_GE(n, 15);
  int seeds = 0, mutants = 0, refused = 0;
  for (const auto& [name, entry] : fuzz::entries()) {
    ASSERT_TRUE(fs::is_directory(dir / name)) << name;
    for (const auto& f : fs::directory_iterator(dir / name)) {
      const std::string s = slurp(f.path());
      EXPECT_TRUE(call(entry, s)) << name << ": seed " << f.path().filename() << " refused";
      ++seeds;
      std::vector<std::string> m;
      for (double frac : {0.0, 0.25, 0.5, 0.75}) m.push_back(s.substr(0, std::size_t(frac * double(s.size()))));
      if (!s.empty()) m.push_back(s.substr(0, s.size() - 1));
      for (int k = 1; k <= 8; ++k) {
        std::string t = s;
        if (t.empty()) break;
        const std::size_t at = (t.size() * std::size_t(k) * 37 / 300) % t.size();
        t[at] = char(t[at] ^ (0x5a + k));
        m.push_back(t);
      }
      for (const auto& t : m) {
        bool ok = false;
        EXPECT_NO_THROW(ok = call(entry, t)) << name << ": a mutation of " << f.path().filename() << " escaped";
        ++mutants;
        refused += !ok;
      }
    }
  }
  std::printf("fuzz entries: %d seeds accepted, %d mutations (%d refused with a lungmps error)\n", seeds, mutants, refused);
  EXPECT_GT(refused, mutants / 4);
  fs::remove_all(dir);
}

TEST(FuzzEntries, RegressionInputsDoNotEscape) {
  const fs::path reg = test::source_dir() / "tests/fuzz/regressions";
  int files = 0;
  for (const auto& [name, entry] : fuzz::entries()) {
    if (!fs::is_directory(reg / name)) continue;
    for (const auto& f : fs::directory_iterator(reg / name)) {
      EXPECT_NO_THROW(call(entry, slurp(f.path()))) << f.path();
      ++files;
    }
  }
  std::printf("fuzz regressions replayed: %d\n", files);
  // Every folder under regressions/ is a known target.
  for (const auto& d : fs::directory_iterator(reg))
    if (d.is_directory()) { EXPECT_TRUE(fuzz::entries().count(d.path().filename().string())) << d.path(); }
}
