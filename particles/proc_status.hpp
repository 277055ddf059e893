#pragma once
// The process's own memory figures from /proc/self/status (Linux): VmRSS (resident now), VmHWM
// (peak resident), in kB; -1 where the file or the key cannot be read.
#include <fstream>
#include <string>

namespace lungmps {

inline long proc_status_kb(const char* key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(f, line))
    if (line.compare(0, k.size(), k) == 0) {
      try {
        return std::stol(line.substr(k.size()));
      } catch (const std::exception&) { return -1; }
    }
  return -1;
}

}  // namespace lungmps
