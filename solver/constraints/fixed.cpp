// fixed: the chosen displacement components of the region's particles (its surface particles only
// with surface_only) are held at zero, u_a = 0 and v_a = 0 for a in `components` (the kick skips
// them through model.fixed_mask).
#include "particles/error.hpp"
#include "solver/constraints/constraints.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {

void check_applies(std::size_t n, const std::string& where) {
  if (!n) throw UsageError(where + " applies to no particle");
}

namespace {

class Fixed final : public Constraint {
 public:
  explicit Fixed(std::size_t n) : n_(n) {}
  std::string type() const override { return "fixed"; }
  std::size_t particles() const override { return n_; }

 private:
  std::size_t n_;
};

struct FixedSpec final : ConstraintSpec {
  std::string components = "xyz";
  bool surface_only = false;
  std::unique_ptr<Constraint> build(BuildContext& ctx) const override {
    std::uint8_t mask = 0;
    for (char ch : components) mask |= std::uint8_t(1u << (ch - 'x'));
    std::size_t hit = 0;
    for (std::size_t i = 0; i < ctx.model.n; ++i)
      if ((!surface_only || ctx.ps.surface[i]) && ctx.region.contains(region, i)) {
        ctx.model.fixed_mask[i] |= mask;
        ++hit;
      }
    check_applies(hit, ctx.where);
    return std::make_unique<Fixed>(hit);
  }
};

std::unique_ptr<ConstraintSpec> read(ConfigReader& c, const SceneReadContext&) {
  auto s = std::make_unique<FixedSpec>();
  s->components = c.text("components", "xyz", "prescribed (zero) displacement components: any of x, y, z");
  if (s->components.empty() || s->components.find_first_not_of("xyz") != std::string::npos)
    c.fail("components", "= \"" + s->components + "\" must be letters from x, y, z");
  s->surface_only = c.boolean("surface_only", false, "hold the region's surface particles only (false: every particle of the region)");
  return s;
}

}  // namespace

ConstraintEntry fixed_entry() {
  return {"fixed", "the `components` (any of x, y, z) held at zero (`surface_only`: on the surface particles only)", read};
}

}  // namespace lungmps::solver
