#pragma once
// The one registry: every formulation, integrator, load, constraint, initial condition and growth a scene
// may name is an entry
// {name, summary, the reader of its own keys, its factory}, listed once in registry.cpp. The scene
// reader looks names up here (an unknown name fails and lists the known ones), and
// `lungmps-simulate --parts` prints the tables the README shows. A new part is its own file, one
// line in registry.cpp and its test.
#include <memory>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "solver/formulation.hpp"
#include "solver/scene.hpp"

namespace lungmps::solver {

class Integrator;

struct FormulationEntry {
  std::string name, summary;
  void (*read)(ConfigReader& r, SceneConfig& sc);  // its own keys of "formulation"
  std::unique_ptr<Formulation> (*make)(const SceneConfig& sc);
};
struct IntegratorEntry {
  std::string name, summary;
  void (*read)(ConfigReader& r, SceneConfig& sc);  // its own keys of "integrator"
  std::unique_ptr<Integrator> (*make)(const SceneConfig& sc);
};
struct LoadEntry {
  std::string name, summary;
  std::unique_ptr<LoadSpec> (*read)(ConfigReader& r, const SceneReadContext& ctx);  // its own keys
};
struct InitialEntry {
  std::string name, summary;
  std::unique_ptr<InitialSpec> (*read)(ConfigReader& r, const SceneReadContext& ctx);
};
struct ConstraintEntry {
  std::string name, summary;
  std::unique_ptr<ConstraintSpec> (*read)(ConfigReader& r, const SceneReadContext& ctx);
};
struct GrowthEntry {
  std::string name, summary;
  std::unique_ptr<GrowthSpec> (*read)(ConfigReader& r, const SceneReadContext& ctx);
};

const std::vector<FormulationEntry>& formulations();
const std::vector<IntegratorEntry>& integrators();
const std::vector<LoadEntry>& loads();
const std::vector<ConstraintEntry>& constraints();
const std::vector<InitialEntry>& initial_conditions();
const std::vector<GrowthEntry>& growths();
const std::vector<std::string>& stress_model_names();  // linear, svk, neo_hookean

// The entry named `name` in `table`; else UsageError "<what> '<name>' is not known (known: ...)".
template <class Entry>
const Entry* find_entry(const std::vector<Entry>& table, const std::string& name) {
  for (const auto& e : table)
    if (e.name == name) return &e;
  return nullptr;
}
template <class Entry>
std::vector<std::string> names_of(const std::vector<Entry>& table) {
  std::vector<std::string> v;
  for (const auto& e : table) v.push_back(e.name);
  return v;
}
std::string join_names(const std::vector<std::string>& names);

std::unique_ptr<Formulation> make_formulation(const SceneConfig& sc);
std::unique_ptr<Integrator> make_integrator(const SceneConfig& sc);

// The tables as Markdown (`lungmps-simulate --parts`): kind, name, summary.
std::string parts_table();

}  // namespace lungmps::solver
