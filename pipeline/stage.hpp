#pragma once
// One command-line grammar and one life cycle for every stage executable (lungmps-<stage>):
//   --help, --version, --out DIR (required), --params FILE, --threads N, --log-level L, --force
// plus the stage's own options. A stage run:
//   1. parses the command line and the parameter file (unknown keys and out-of-range values fail),
//   2. creates DIR, takes DIR/.<stage>.lock, opens DIR/<stage>.log (command line, version, start),
//   3. writes the effective parameters to DIR/<stage>.params.json,
//   4. runs the stage body, whose outputs are written atomically,
//   5. ends with DIR/<stage>.json: inputs (path + sha256), results, outputs, wall time.
// Exit codes: 0 ok, 1 usage or config, 2 input I/O, 3 numerical failure.
#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "pipeline/log.hpp"

namespace lungmps {

struct StageOption {
  std::string name;     // without the leading dashes
  std::string metavar;  // empty for a flag
  std::string help;
  bool required = false;
};

class StageContext {
 public:
  std::string stage;
  std::filesystem::path out;
  Logger& log;
  int threads = 1;
  nlohmann::json params;   // effective parameters
  nlohmann::json results = nlohmann::json::object();
  nlohmann::json inputs = nlohmann::json::array();
  nlohmann::json outputs = nlohmann::json::array();

  StageContext(std::string s, Logger& l) : stage(std::move(s)), log(l) {}
  bool has(const std::string& opt) const { return args_.count(opt) > 0; }
  const std::string& arg(const std::string& opt) const;  // throws UsageError when absent
  std::string arg_or(const std::string& opt, const std::string& def) const;
  std::filesystem::path output(const std::string& name) const { return out / name; }
  void add_input(const std::string& role, const std::string& path);  // records sha256
  void add_output(const std::string& name);
  std::map<std::string, std::string>& args() { return args_; }

 private:
  std::map<std::string, std::string> args_;
};

struct StageDef {
  std::string name;         // "segment" -> lungmps-segment
  std::string summary;      // one line: the manual page's NAME
  std::string description;  // one paragraph for --help
  std::vector<StageOption> options;
  // Reads the stage parameters (typed, with defaults and ranges) from the --params file.
  std::function<void(ConfigReader&)> read_params;
  std::function<void(StageContext&)> run;
  // Questions a stage answers on stdout without a run (no --out, nothing written): when one of
  // these flags is given, `query` runs instead of `run` (e.g. lungmps-phases --count).
  std::vector<std::string> query_flags;
  std::function<void(StageContext&)> query;
};

int run_stage(const StageDef& def, int argc, char** argv);

// Parses "x,y,z" (or any count of comma-separated numbers); names the option on error.
std::vector<double> parse_number_list(const std::string& opt, const std::string& text, std::size_t n = 0);

}  // namespace lungmps
