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
#include "pipeline/stage/log.hpp"

namespace lungmps {

// A command-line option, typed: its value is checked (type, range, choices) before the stage body
// runs, --help and the manual page show its type and default, and the effective value of every
// option (given or default) is written to DIR/<stage>.params.json under "options", so that the
// file given back as --params repeats the run (the command line overrides it).
enum class OptionType { text, flag, number, integer, numbers, integers, choice };

struct StageOption {
  StageOption(std::string n, std::string m, std::string h, bool req = false)
      : name(std::move(n)), metavar(std::move(m)), help(std::move(h)), required(req) {}
  std::string name;     // without the leading dashes
  std::string metavar;  // empty for a flag
  std::string help;
  bool required = false;
  OptionType type = OptionType::text;  // a flag when metavar is empty
  nlohmann::json def = nullptr;        // the default (null: none; the option is then absent unless given)
  Range range = Range::any();          // number, numbers; integer, integers: [range.lo, range.hi]
  std::size_t count = 0;               // numbers, integers: how many (0: any)
  std::vector<std::string> choices;    // choice

  static StageOption flag(std::string name, std::string help);
  static StageOption number(std::string name, std::string metavar, std::string help, nlohmann::json def, Range r);
  static StageOption integer(std::string name, std::string metavar, std::string help, nlohmann::json def, long lo, long hi);
  static StageOption numbers(std::string name, std::string metavar, std::string help, std::size_t count, Range r);
  static StageOption integers(std::string name, std::string metavar, std::string help, long lo, long hi);
  static StageOption choice(std::string name, std::string metavar, std::string help, std::string def, std::vector<std::string> choices);
  // "number in (0, inf), default 5" for --help.
  std::string describe() const;
};

class StageContext {
 public:
  std::string stage;
  std::filesystem::path out;
  Logger& log;
  int threads = 1;
  nlohmann::json params;  // effective parameters
  nlohmann::json results = nlohmann::json::object();
  nlohmann::json inputs = nlohmann::json::array();
  nlohmann::json outputs = nlohmann::json::array();

  nlohmann::json options = nlohmann::json::object();  // every stage option's effective value (typed; null: absent)

  StageContext(std::string s, Logger& l) : stage(std::move(s)), log(l) {}
  // Given on the command line or in the --params file's "options".
  bool has(const std::string& opt) const { return args_.count(opt) > 0; }
  const std::string& arg(const std::string& opt) const;  // the text as given; throws UsageError when absent
  std::string arg_or(const std::string& opt, const std::string& def) const;
  // Typed effective values (the default where not given); UsageError when the option has neither.
  double number(const std::string& opt) const;
  long integer(const std::string& opt) const;
  std::vector<double> numbers(const std::string& opt) const;
  std::vector<long> integers(const std::string& opt) const;
  std::string text(const std::string& opt) const;  // text and choice options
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
