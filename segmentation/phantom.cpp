#include "segmentation/phantom.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace lungmps::seg {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Field of view (mm) and body geometry.
constexpr double kXmin = -190, kXmax = 190, kYmin = -150, kYmax = 150;
constexpr double kBodyA = 170, kBodyB = 115;  // LR and AP semi-axes of the body outline
constexpr double kFat = 8;                    // subcutaneous fat thickness
constexpr double kLungWall = 0.80;            // lungs stay inside this fraction of the body outline
// Lung shapes: centre (x, y), semi-axes, apex, the level where the apex dome starts, diaphragm.
constexpr double kLungCx = 78, kLungCy = 5, kLungA = 55, kLungB = 80;
constexpr double kApexZ = 120, kDomeStartZ = -30;
constexpr double kBaseZ = -120, kDomeH = 40;  // diaphragm: lowest (recess) level and dome height
// Reference extent used by the SI displacement field (apex -> base).
constexpr double kFieldTopZ = 120, kFieldBottomZ = -90;

struct Segment {
  Vec3d a, b;
  double r0, r1;  // radius at a and at b
};

// Trachea, main bronchi (lumen radii) and vessels (from the hila outwards), mirrored per side.
const Segment kTrachea{{0, -5, 160}, {0, -5, 45}, 9, 9};
const Segment kBronchi[2] = {{{0, -5, 45}, {-48, 5, 15}, 6.5, 5.5}, {{0, -5, 45}, {52, 5, 5}, 6, 5}};
const Segment kVesselsR[] = {{{-25, 0, 10}, {-95, -40, 65}, 3.5, 2.0}, {{-25, 0, 10}, {-110, 25, -35}, 3.5, 2.0},
                             {{-25, 0, 10}, {-85, 50, 75}, 3.0, 1.8},  {{-25, 0, 10}, {-75, -45, -55}, 3.0, 1.8},
                             {{-25, 0, 10}, {-120, 0, 5}, 3.0, 1.8},   {{-25, 5, -5}, {-60, 55, -70}, 3.0, 1.8}};
const Segment kVesselsL[] = {{{25, 0, 10}, {95, -40, 65}, 3.5, 2.0},
                             {{25, 0, 10}, {120, 10, 10}, 3.0, 1.8},
                             {{25, 0, 10}, {85, 50, 75}, 3.0, 1.8},
                             {{25, 5, 0}, {115, 55, -20}, 3.0, 1.8}};

double seg_dist(const Vec3d& p, const Segment& s, double* radius) {
  const double d[3] = {s.b[0] - s.a[0], s.b[1] - s.a[1], s.b[2] - s.a[2]};
  const double w[3] = {p[0] - s.a[0], p[1] - s.a[1], p[2] - s.a[2]};
  const double L2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
  double t = (w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / L2;
  t = std::clamp(t, 0.0, 1.0);
  const double q[3] = {w[0] - t * d[0], w[1] - t * d[1], w[2] - t * d[2]};
  if (radius) *radius = s.r0 + t * (s.r1 - s.r0);
  return std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
}

bool in_segment(const Vec3d& p, const Segment& s, double grow = 0) {
  double r;
  const double d = seg_dist(p, s, &r);
  return d <= r + grow;
}

double body_r(double x, double y) { return std::sqrt((x / kBodyA) * (x / kBodyA) + (y / kBodyB) * (y / kBodyB)); }

double smoothstep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// SplitMix64: a deterministic hash for per-voxel noise.
std::uint64_t mix(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

double gauss(std::uint64_t key) {
  const std::uint64_t a = mix(key), b = mix(key ^ 0x5bd1e995ULL);
  const double u1 = (double(a >> 11) + 0.5) / 9007199254740992.0;
  const double u2 = double(b >> 11) / 9007199254740992.0;
  return std::sqrt(-2 * std::log(u1)) * std::cos(2 * kPi * u2);
}

}  // namespace

ThoraxPhantom::ThoraxPhantom(const PhantomSpec& spec)
    : spec_(spec), scale_(spec.anatomy_scale), tumor_c_(to_ref(spec.tumor_centre_mm)), tumor_r_(spec.tumor_radius_mm / spec.anatomy_scale) {
  const double lo[3] = {kXmin, kYmin, spec.fov_z_mm[0]}, hi[3] = {kXmax, kYmax, spec.fov_z_mm[1]};
  for (int a = 0; a < 3; ++a) {
    grid_.spacing[a] = spec.spacing_mm[a];
    grid_.size[a] = std::size_t(std::lround((hi[a] - lo[a]) / spec.spacing_mm[a]));
    grid_.origin[a] = lo[a] + 0.5 * spec.spacing_mm[a];
  }
}

int ThoraxPhantom::lung_side(const Vec3d& X) const {
  const double x = X[0], y = X[1], z = X[2];
  if (z > kApexZ || z < kBaseZ) return 0;
  if (body_r(x, y) >= kLungWall) return 0;
  const int side = x < 0 ? 1 : 2;  // LPS: -x is the patient's right
  const double cx = side == 1 ? -kLungCx : kLungCx;
  double s = 1;
  if (z > kDomeStartZ) s = std::sqrt(std::max(0.0, 1 - std::pow((z - kDomeStartZ) / (kApexZ - kDomeStartZ), 2)));
  if (s <= 0) return 0;
  const double ex = (x - cx) / (kLungA * s), ey = (y - kLungCy) / (kLungB * s);
  if (ex * ex + ey * ey > 1) return 0;
  const double dx = (x - cx) / kLungA, dy = (y - kLungCy) / kLungB;
  const double dome = kBaseZ + kDomeH * (1 - dx * dx - dy * dy);
  if (z < dome) return 0;
  if (side == 2) {  // the heart takes room from the left lung
    const double hx = (x - 25) / 66, hy = (y + 35) / 56, hz = (z + 55) / 62;
    if (hx * hx + hy * hy + hz * hz < 1) return 0;
  }
  return side;
}

bool ThoraxPhantom::in_tumor(const Vec3d& X) const {
  const double dt[3] = {X[0] - tumor_c_[0], X[1] - tumor_c_[1], X[2] - tumor_c_[2]};
  return dt[0] * dt[0] + dt[1] * dt[1] + dt[2] * dt[2] <= tumor_r_ * tumor_r_;
}

bool ThoraxPhantom::lung_tissue(const Vec3d& X, Tissue* t, bool with_tumor) const {
  const int side = lung_side(X);
  if (!side) return false;
  if (with_tumor && in_tumor(X)) {
    *t = {30.f, kTumor};
    return true;
  }
  const Segment& br = kBronchi[side - 1];
  double r;
  const double d = seg_dist(X, br, &r);
  if (d <= r) {
    *t = {-1000.f, kAirway};
    return true;
  }
  const std::uint8_t lab = side == 1 ? kRightLung : kLeftLung;
  if (d <= r + 1.5) {
    *t = {40.f, lab};
    return true;
  }  // bronchial wall
  const auto* vs = side == 1 ? kVesselsR : kVesselsL;
  const int nv = side == 1 ? int(std::size(kVesselsR)) : int(std::size(kVesselsL));
  for (int v = 0; v < nv; ++v)
    if (in_segment(X, vs[v])) {
      *t = {40.f, lab};
      return true;
    }
  // Parenchyma, slightly denser posteriorly (gravity, supine).
  *t = {float(-860 + 20 * (X[1] + 75) / 160), lab};
  return true;
}

ThoraxPhantom::Tissue ThoraxPhantom::static_tissue(const Vec3d& p) const {
  const double x = p[0], y = p[1], z = p[2];
  if (y >= 116 && y <= 124 && std::fabs(x) <= 180) return {200.f, kBackground};  // couch
  const double rb = body_r(x, y);
  if (rb > 1) return {-1000.f, kBackground};
  if (in_segment(p, kTrachea) || in_segment(p, kBronchi[0]) || in_segment(p, kBronchi[1])) return {-1000.f, kAirway};
  // Spine: vertebral bodies with discs, and the posterior process.
  const double sy = y - 88;
  if (x * x + sy * sy < 16 * 16 || (std::fabs(x) < 6 && y > 88 && y < 108))
    return {std::fmod(z + 300, 30.0) < 24 ? 700.f : 60.f, kBackground};
  // Ribs: bands just inside the outline, sloping (posterior end higher); sternum anteriorly.
  if (rb > 0.86 && rb < 0.91 && !(y < 0 && std::fabs(x) < 30)) {
    for (double zk = -110; zk <= 110; zk += 25)
      if (std::fabs(z - (zk + 0.12 * y)) < 5) return {700.f, kBackground};
  }
  if (std::fabs(x) < 15 && y < -98 && y > -110 && z > -70 && z < 85) return {700.f, kBackground};
  const double fa = kBodyA - kFat, fb = kBodyB - kFat;
  if ((x / fa) * (x / fa) + (y / fb) * (y / fb) > 1) return {-100.f, kBackground};
  return {40.f, kBackground};
}

Breath breath_of(Phase p) { return p == Phase::exhale ? Breath{0, 0, 0} : Breath{1, 1, 1}; }

Breath cycle_phase(int k, int n, double h) {
  const double th = 2 * kPi * double(k) / double(n), a = 0.5 * (1 - std::cos(th));
  return {a, a + 0.5 * h * std::sin(th), a};
}

Vec3d ThoraxPhantom::displacement(const Vec3d& X, const Breath& b) const { return scaled(ref_displacement(to_ref(X), b)); }

Vec3d ThoraxPhantom::inhale_to_exhale(const Vec3d& x) const { return scaled(ref_inhale_to_exhale(to_ref(x))); }

bool ThoraxPhantom::ball_in_lung(const Vec3d& x, double r_mm) const {
  const Vec3d c = to_ref(x);
  const double r = r_mm / scale_;
  int side = 0;
  // The centre and 98 points on three shells (r/3, 2r/3, r): a Fibonacci sphere each.
  for (int shell = 0; shell <= 3; ++shell) {
    const int n = shell == 0 ? 1 : 32 + 2 * shell;
    for (int k = 0; k < n; ++k) {
      Vec3d p = c;
      if (shell > 0) {
        const double zz = 1 - 2 * (k + 0.5) / n, rr = std::sqrt(1 - zz * zz), ph = k * 2.399963229728653;
        const double rs = r * shell / 3;
        p = {c[0] + rs * rr * std::cos(ph), c[1] + rs * rr * std::sin(ph), c[2] + rs * zz};
      }
      Tissue t;
      if (!lung_tissue(p, &t, false) || t.label == kAirway) return false;
      const int sd = lung_side(p);
      if (side && sd != side) return false;
      side = sd;
    }
  }
  return true;
}

PhantomSpec vary_patient(PhantomSpec base, std::uint64_t seed) {
  std::uint64_t state = seed;
  auto uniform = [&](double lo, double hi) {
    state = mix(state);
    return lo + (hi - lo) * double(state >> 11) / 9007199254740992.0;
  };
  base.seed = seed;
  base.anatomy_scale = uniform(0.88, 1.05);
  base.tumor_radius_mm = uniform(8, 15);
  base.tumor_centre_mm = {0, 0, 0};
  // Candidate places inside either lung's bounding box (patient frame), the first that fits wins.
  const double s = base.anatomy_scale;
  for (int attempt = 0; attempt < 5000; ++attempt) {
    const double side = uniform(0, 1) < 0.5 ? -1 : 1;
    const Vec3d c{side * uniform(kLungCx - kLungA, kLungCx + kLungA) * s, uniform(kLungCy - kLungB, kLungCy + kLungB) * s,
                  uniform(kBaseZ, kApexZ) * s};
    PhantomSpec trial = base;
    trial.tumor_centre_mm = c;
    if (ThoraxPhantom(trial).ball_in_lung(c, base.tumor_radius_mm + 6)) return trial;
  }
  throw std::runtime_error("vary_patient: no place for the tumor found (seed " + std::to_string(seed) + ")");
}

Vec3d ThoraxPhantom::ref_displacement(const Vec3d& X, const Breath& b) const {
  const double w = smoothstep((kFieldTopZ - X[2]) / (kFieldTopZ - kFieldBottomZ));
  const double yp = kLungCy + kLungB, ya = kLungCy - kLungB;
  return {b.lr * (spec_.lr_expansion_mm * X[0] / (kLungCx + kLungA)), b.ap * (-spec_.ap_expansion_mm * (yp - X[1]) / (yp - ya)),
          b.si * (-spec_.diaphragm_descent_mm * w)};
}

double ThoraxPhantom::jacobian(const Vec3d& X, const Breath& br) const {
  const double h = 0.5;
  double J[3][3];
  for (int c = 0; c < 3; ++c) {
    Vec3d a = X, b = X;
    a[c] -= h;
    b[c] += h;
    const auto ua = ref_displacement(a, br), ub = ref_displacement(b, br);
    for (int r = 0; r < 3; ++r) J[r][c] = (r == c ? 1.0 : 0.0) + (ub[r] - ua[r]) / (2 * h);
  }
  return J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) - J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
         J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
}

Vec3d ThoraxPhantom::ref_inhale_to_exhale(const Vec3d& x, const Breath& b) const {
  Vec3d X = x;
  for (int it = 0; it < 30; ++it) {
    const auto u = ref_displacement(X, b);
    const Vec3d next{x[0] - u[0], x[1] - u[1], x[2] - u[2]};
    const double e = std::fabs(next[0] - X[0]) + std::fabs(next[1] - X[1]) + std::fabs(next[2] - X[2]);
    X = next;
    if (e < 1e-9) break;
  }
  return X;
}

ThoraxPhantom::Tissue ThoraxPhantom::tissue(const Vec3d& xs, const Breath& b) const {
  Tissue t;
  // The table shift (the whole anatomy moved; its SI fraction of it in a cycle's phase).
  const Vec3d x{xs[0] - b.si * spec_.table_shift_mm[0] / scale_, xs[1] - b.si * spec_.table_shift_mm[1] / scale_,
                xs[2] - b.si * spec_.table_shift_mm[2] / scale_};
  if (b.at_rest()) {
    if (lung_tissue(x, &t, true)) return t;
    return static_tissue(x);
  }
  // The tumor is stiff: it moves rigidly with the displacement of its centre.
  const auto uc = ref_displacement(tumor_c_, b);
  if (in_tumor({x[0] - uc[0], x[1] - uc[1], x[2] - uc[2]})) return {30.f, kTumor};
  const Vec3d X = ref_inhale_to_exhale(x, b);
  if (lung_tissue(X, &t, false)) {
    if (t.hu < -500 && t.label != kAirway) t.hu = float(-1000 + (t.hu + 1000) / jacobian(X, b));
    return t;
  }
  return static_tissue(x);
}

PhantomCase ThoraxPhantom::make(const Breath& br, int noise_stream) const {
  PhantomCase c;
  c.ct = CtVolume(grid_);
  c.labels = LabelVolume(grid_);
  const int ss = std::max(1, spec_.supersample);
  const long nz = long(grid_.size[2]);
#pragma omp parallel for schedule(dynamic, 1)
  for (long k = 0; k < nz; ++k) {
    for (std::size_t j = 0; j < grid_.size[1]; ++j) {
      for (std::size_t i = 0; i < grid_.size[0]; ++i) {
        const Vec3d centre = grid_.to_physical(double(i), double(j), double(k));
        c.labels.at(i, j, std::size_t(k)) = tissue(to_ref(centre), br).label;
        double sum = 0;
        for (int a = 0; a < ss; ++a)
          for (int b = 0; b < ss; ++b)
            for (int d = 0; d < ss; ++d) {
              const double fi = double(i) + (a + 0.5) / ss - 0.5, fj = double(j) + (b + 0.5) / ss - 0.5,
                           fk = double(k) + (d + 0.5) / ss - 0.5;
              sum += tissue(to_ref(grid_.to_physical(fi, fj, fk)), br).hu;
            }
        const std::size_t lin = grid_.linear(i, j, std::size_t(k));
        const std::uint64_t stream = noise_stream == 0 ? 0 : 0x8000000000ULL * std::uint64_t(noise_stream);
        const std::uint64_t key = spec_.seed * 0x100000001b3ULL + stream + lin;
        const double hu = sum / (ss * ss * ss) + spec_.noise_hu * gauss(key);
        c.ct.data[lin] = std::int16_t(std::lround(std::clamp(hu, -1024.0, 3071.0)));
      }
    }
  }
  return c;
}

std::vector<Landmark> ThoraxPhantom::landmarks(const Breath& b) const {
  // On a lattice of the patient frame (landmark_step_mm apart), taken where it falls in the lungs.
  std::vector<Landmark> out;
  const double s = spec_.landmark_step_mm / scale_;  // the step in the reference frame
  int n = 0;
  for (double z = kBaseZ; z <= kApexZ; z += s)
    for (double y = -150; y <= 150; y += s)
      for (double x = -190; x <= 190; x += s) {
        const Vec3d X{x + 0.5 * s, y + 0.5 * s, z + 0.5 * s};
        Tissue t;
        if (!lung_tissue(X, &t, true) || t.label == kAirway) continue;
        const auto u = ref_displacement(t.label == kTumor ? tumor_c_ : X, b);
        char name[32];
        std::snprintf(name, sizeof name, "p%04d", ++n);
        out.push_back({name, scaled(X), shifted(scaled({X[0] + u[0], X[1] + u[1], X[2] + u[2]}), b)});
      }
  const auto u = ref_displacement(tumor_c_, b);
  out.push_back({"tumor_centre", scaled(tumor_c_), shifted(scaled({tumor_c_[0] + u[0], tumor_c_[1] + u[1], tumor_c_[2] + u[2]}), b)});
  return out;
}

}  // namespace lungmps::seg
