#pragma once
// Paths the tests use: the shared public data (skipped when absent), the source tree, the binaries.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace lungmps::test {

inline std::string env_or(const char* name, const std::string& def) {
  const char* v = std::getenv(name);
  return v && *v ? std::string(v) : def;
}
inline std::filesystem::path shared_data() { return env_or("LUNGMPS_SHARED_DATA", LUNGMPS_SHARED_DATA_DEFAULT); }
inline std::filesystem::path source_dir() { return env_or("LUNGMPS_SOURCE_DIR", LUNGMPS_SOURCE_DIR_DEFAULT); }
inline std::filesystem::path bin_dir() { return env_or("LUNGMPS_BIN_DIR", LUNGMPS_BIN_DIR_DEFAULT); }

// A fresh scratch folder per test.
inline std::filesystem::path scratch(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() / ("lungmps-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

// The bytes of a file ("" when it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), {});
}

// Writes a file (a fixture).
inline void write_file(const std::filesystem::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  f << text;
}

// Runs a shell command, returns its exit status (0..255).
inline int run(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 255;
}

// The standard output of a shell command ("" when it cannot start).
inline std::string output_of(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[4096];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    pclose(p);
  }
  return out;
}

}  // namespace lungmps::test

#define LUNGMPS_REQUIRE_SHARED(rel)                                                                                                 \
  do {                                                                                                                              \
    if (!std::filesystem::exists(::lungmps::test::shared_data() / (rel)))                                                           \
      GTEST_SKIP() << "shared data " << (::lungmps::test::shared_data() / (rel)).string() << " is absent; set LUNGMPS_SHARED_DATA"; \
  } while (0)
