#pragma once
// The label values every stage shares: lungmps-segment writes them, the others read them (and a
// user's own label maps follow them). One name for each, for reports and logs.
#include <cstdint>
#include <string>

namespace lungmps {

namespace label {
inline constexpr std::uint8_t background = 0;
inline constexpr std::uint8_t right_lung = 1;
inline constexpr std::uint8_t left_lung = 2;
inline constexpr std::uint8_t airways = 3;
inline constexpr std::uint8_t tumor = 4;
}  // namespace label

// "right_lung", "left_lung", "airways", "tumor", or "other".
inline const char* label_name(std::uint8_t l) {
  switch (l) {
    case label::right_lung: return "right_lung";
    case label::left_lung: return "left_lung";
    case label::airways: return "airways";
    case label::tumor: return "tumor";
    default: return "other";
  }
}
// The report key: the name, or "label_N" for a label of no name.
inline std::string label_key(std::uint8_t l) {
  const std::string n = label_name(l);
  return n == "other" ? "label_" + std::to_string(l) : n;
}
// The tissue a simulation carries (the lungs and the tumor; not the airways).
inline bool is_tissue(std::uint8_t l) { return l == label::right_lung || l == label::left_lung || l == label::tumor; }

}  // namespace lungmps
