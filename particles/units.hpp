#pragma once
// Physical units. On disk every length is in millimetres in the patient (LPS) frame, as ITK reads
// images: +x towards the patient's Left, +y Posterior, +z Superior. Inside the solver every
// quantity is SI (m, s, kg, Pa). These are the only functions that convert lengths between the two.
#include <array>

namespace lungmps::units {

constexpr double kMetresPerMillimetre = 1e-3;

constexpr double mm_to_si(double mm) { return mm * kMetresPerMillimetre; }
constexpr double si_to_mm(double m) { return m / kMetresPerMillimetre; }
// A quantity per millimetre (a stiffness in Pa/mm) per metre.
constexpr double per_mm_to_si(double per_mm) { return per_mm / kMetresPerMillimetre; }
constexpr double mm3_to_si(double mm3) { return mm3 * 1e-9; }
constexpr double si_to_mm3(double m3) { return m3 * 1e9; }

inline std::array<double, 3> mm_to_si(const std::array<double, 3>& p) { return {mm_to_si(p[0]), mm_to_si(p[1]), mm_to_si(p[2])}; }
inline std::array<double, 3> si_to_mm(const std::array<double, 3>& p) { return {si_to_mm(p[0]), si_to_mm(p[1]), si_to_mm(p[2])}; }

}  // namespace lungmps::units
