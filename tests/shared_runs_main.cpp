// lungmps_test_fixtures NAME: the setup of CTest fixture NAME (tests/shared_runs.hpp), made afresh.
#include <cstdio>
#include <exception>

#include "shared_runs.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: lungmps_test_fixtures NAME\n");
    return 1;
  }
  try {
    const auto dir = lungmps::test::shared_run(argv[1], true);
    std::printf("%s: %s\n", argv[1], std::filesystem::exists(dir) ? dir.c_str() : "skipped (its shared input is absent)");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
