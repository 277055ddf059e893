// The documents against the code: each stage's guide shows its current --help, the README stays a
// README, the parts table is the registry's, and the repository's text speaks of the product only.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "test_env.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

// docs/stages/<stage>.md holds `lungmps-<stage> --help` as the binary prints it (scripts/stage-docs.sh
// writes it), so that the guides cannot drift from the options.
TEST(Docs, EveryStageGuideShowsItsCurrentOptions) {
  std::size_t guides = 0;
  for (const auto& f : fs::directory_iterator(test::source_dir() / "docs/stages")) {
    if (f.path().extension() != ".md") continue;
    ++guides;
    const std::string stage = f.path().stem().string();
    const std::string text = test::slurp(f.path());
    const auto b = text.find("<!-- help:begin -->\n```text\n"), e = text.find("```\n<!-- help:end -->");
    ASSERT_NE(b, std::string::npos) << f.path() << " has no help block (scripts/stage-docs.sh)";
    ASSERT_NE(e, std::string::npos) << f.path();
    const std::string shown = text.substr(b + 28, e - (b + 28));
    const std::string help = test::output_of((test::bin_dir() / ("lungmps-" + stage)).string() + " --help");
    EXPECT_EQ(shown, help) << f.path() << " differs from lungmps-" << stage << " --help: run scripts/stage-docs.sh";
  }
  EXPECT_GE(guides, 6u);
}

// The README is what it is for: under 250 lines, the two commands first.
TEST(Docs, TheReadmeIsShort) {
  const std::string r = test::slurp(test::source_dir() / "README.md");
  std::size_t lines = 0;
  for (char c : r) lines += c == '\n';
  EXPECT_LT(lines, 250u);
  EXPECT_LT(r.find("make demo"), r.find("## Worked examples"));
}

// The README's table of worked examples is make results' (scripts/results.py writes both): each of its
// figures stands in docs/results.md.
TEST(Docs, TheReadmesFiguresAreTheResults) {
  const std::string r = test::slurp(test::source_dir() / "README.md"), res = test::slurp(test::source_dir() / "docs/results.md");
  const auto b = r.find("<!-- results:begin -->"), e = r.find("<!-- results:end -->");
  ASSERT_NE(b, std::string::npos);
  ASSERT_NE(e, std::string::npos);
  std::istringstream rows(r.substr(b, e - b));
  std::size_t n = 0;
  for (std::string row; std::getline(rows, row);) {
    if (row.rfind("| ", 0) != 0 || row.find(" mm (") == std::string::npos) continue;
    const auto last = row.rfind(" | ");
    const std::string figure = row.substr(last + 3, row.size() - last - 5);
    EXPECT_NE(res.find(figure), std::string::npos) << "the README's " << figure << " is not in docs/results.md (make results)";
    ++n;
  }
  EXPECT_GE(n, 4u);
}

// No text of the repository outside tests/ names the rounds of work that made it or work items by
// number: history belongs to git log and CHANGELOG.md (skipped where the source is not a git checkout).
TEST(Docs, TheRepositorySpeaksOfTheProductOnly) {
  const std::string src = test::source_dir().string();
  if (test::run("git -C " + src + " rev-parse --is-inside-work-tree >/dev/null 2>&1") != 0) GTEST_SKIP() << src << " is not a git checkout";
  const std::string found = test::output_of("cd " + src +
                                            " && { git ls-files; git ls-files --others --exclude-standard; } | grep -v '^tests/' | "
                                            "xargs -d '\\n' grep -nIiE 'session|issue [0-9]' 2>/dev/null");
  EXPECT_EQ(found, "") << "history in the product's text:\n" << found;
}
