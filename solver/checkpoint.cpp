// The simulation's checkpoint (format 5): one visit function for both directions.
#include "solver/checkpoint.hpp"

#include "solver/integrators/integrator.hpp"
#include "solver/simulation.hpp"

namespace lungmps::solver {

namespace {
constexpr char kMagic[9] = "LMPSCKP5";
}

void Simulation::visit(Archive& a) {
  std::uint64_t n = model_.n;
  a.value(n);
  if (n != model_.n) throw InputError("checkpoint: holds " + std::to_string(n) + " particles, the model has " + std::to_string(model_.n));
  a.value(state_.t);
  a.value(state_.step);
  a.value(work_);
  a.value(dissipated_);
  a.value(constraint_work_);
  a.value(growth_work_);
  a.value(growth_t_);
  a.value(growth_p_);
  for (auto* v : {&state_.x, &state_.y, &state_.z, &state_.vx, &state_.vy, &state_.vz, &state_.qw, &state_.qx, &state_.qy, &state_.qz,
                  &state_.wx, &state_.wy, &state_.wz, &f_.fx, &f_.fy, &f_.fz, &f_.tx, &f_.ty, &f_.tz})
    a.array(*v);
  std::vector<double> warm, warm_before;
  if (!a.loading() && visc_) {
    warm = visc_->warm_start();
    warm_before = visc_->warm_start_before();
  }
  a.array(warm);
  a.array(warm_before);
  if (a.loading()) {
    for (const auto* w : {&warm, &warm_before})
      if (!w->empty() && w->size() != 3 * model_.n) throw InputError("checkpoint: the viscosity warm start has the wrong size");
    if (visc_) visc_->set_warm_start(std::move(warm), std::move(warm_before));
  }
  integrator_->visit(a);
}

std::vector<char> Simulation::save() const {
  Archive a;
  std::vector<char> b(kMagic, kMagic + 8);
  const_cast<Simulation*>(this)->visit(a);  // writing leaves the simulation as it is
  b.insert(b.end(), a.bytes().begin(), a.bytes().end());
  return b;
}

void Simulation::load(const std::vector<char>& b) {
  static const char* older[] = {"format 1, before the viscosity warm start", "format 2, before the extrapolated viscosity warm start",
                                "format 3, before the integrators kept their own state", "format 4, before the growth's work"};
  for (int k = 0; k < 4; ++k)
    if (b.size() >= 8 && std::memcmp(b.data(), ("LMPSCKP" + std::to_string(k + 1)).c_str(), 8) == 0)
      throw InputError(std::string("checkpoint: written by an older lungmps (") + older[k] + "); run again without --resume");
  if (b.size() < 8 || std::memcmp(b.data(), kMagic, 8) != 0) throw InputError("checkpoint: not a lungmps checkpoint");
  const std::vector<char> body(b.begin() + 8, b.end());
  Archive a(body);
  power_valid_ = false;
  visit(a);
}

std::vector<char> frame_checkpoint(const std::vector<char>& sim, const std::string& trailer) {
  std::vector<char> f;
  f.reserve(8 + sim.size() + trailer.size());
  const std::uint64_t len = sim.size();
  const char* p = reinterpret_cast<const char*>(&len);
  f.insert(f.end(), p, p + 8);
  f.insert(f.end(), sim.begin(), sim.end());
  f.insert(f.end(), trailer.begin(), trailer.end());
  return f;
}

std::pair<std::vector<char>, std::string> unframe_checkpoint(const std::vector<char>& file, const std::string& source) {
  std::uint64_t len = 0;
  if (file.size() < 8) throw InputError(source + ": truncated checkpoint");
  std::memcpy(&len, file.data(), 8);
  if (len > file.size() - 8) throw InputError(source + ": truncated checkpoint");
  return {std::vector<char>(file.begin() + 8, file.begin() + 8 + long(len)), std::string(file.begin() + 8 + long(len), file.end())};
}

}  // namespace lungmps::solver
