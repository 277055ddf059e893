// lungmps-fuzz-seeds DIR: writes the seed corpus of every fuzz target under DIR/<target>/.
#include <cstdio>

#include "fuzz_entries.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: lungmps-fuzz-seeds DIR\n");
    return 1;
  }
  const int n = lungmps::fuzz::write_seeds(argv[1]);
  std::fprintf(stderr, "%d seed files under %s\n", n, argv[1]);
  return 0;
}
