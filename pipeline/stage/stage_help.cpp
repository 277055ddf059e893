// --help and --man of every stage, from its option table and parameter reader (they cannot drift).
#include <algorithm>
#include <cctype>
#include <iostream>

#include "lungmps_version.hpp"
#include "pipeline/stage/stage_internal.hpp"

namespace lungmps::stage_detail {

namespace {
// Every parameter with its type, default and range, from the stage's own reader run on no file.
std::vector<std::string> param_help_lines(const StageDef& def) {
  if (!def.read_params) return {};
  nlohmann::json empty = nlohmann::json::object();
  ConfigReader r(empty, "defaults");
  def.read_params(r);
  return r.help_lines();
}

// Text for troff: backslashes and minus signs escaped, no line starting with a control character.
std::string troff(const std::string& text) {
  std::string o;
  bool line_start = true;
  for (char c : text) {
    if (line_start && (c == '.' || c == '\'')) o += "\\&";
    if (c == '\\') o += "\\e";
    else if (c == '-') o += "\\-";
    else o += c;
    line_start = c == '\n';
  }
  return o;
}
}  // namespace

std::vector<StageOption> common_options() {
  return {{"out", "DIR", "output folder (required)", true},
          {"params", "FILE", "JSON parameter file (unknown keys and out-of-range values are errors)", false},
          {"threads", "N", "OpenMP threads (default: all cores)", false},
          {"log-level", "LEVEL", "error|warn|info|debug (default info)", false},
          {"force", "", "run even if another run holds the folder's lock", false},
          {"help", "", "print this help and the parameters with their defaults", false},
          {"man", "", "print this help as a manual page (troff; the build installs it: man lungmps-<stage>)", false},
          {"version", "", "print the version", false}};
}

void print_help(const StageDef& def) {
  std::cout << "usage: lungmps-" << def.name << " [options]\n\n" << def.description << "\n\noptions:\n";
  auto show = [](const StageOption& o) {
    std::string l = "  --" + o.name + (o.metavar.empty() ? "" : " " + o.metavar);
    if (l.size() < 28) l += std::string(28 - l.size(), ' ');
    const std::string d = o.describe();
    std::cout << l << " " << o.help << (d.empty() ? "" : " [" + d + "]") << (o.required && o.name != "out" ? " (required)" : "") << "\n";
  };
  for (const auto& o : def.options) show(o);
  for (const auto& o : common_options()) show(o);
  const auto lines = param_help_lines(def);
  if (!lines.empty()) {
    std::cout << "\nparameters (--params FILE, JSON):\n";
    for (const auto& l : lines) std::cout << "  " << l << "\n";
  }
  std::cout << "\nexit codes: 0 ok, 1 usage or config, 2 input I/O, 3 numerical failure\n";
}

// The manual page, from the same option table and parameter reader as --help (it cannot drift).
void print_man(const StageDef& def) {
  std::string upper = "LUNGMPS-" + def.name;
  for (auto& c : upper) c = char(std::toupper(static_cast<unsigned char>(c)));
  const std::string first = def.summary.empty() ? def.description.substr(0, def.description.find('\n')) : def.summary;
  std::cout << ".TH " << upper << " 1 \"\" \"lungmps " << LUNGMPS_VERSION << "\" \"lungmps manual\"\n"
            << ".SH NAME\nlungmps\\-" << troff(def.name) << " \\- " << troff(first) << "\n.SH SYNOPSIS\n.B lungmps\\-" << troff(def.name)
            << "\n";
  for (const auto& o : def.options)
    if (o.required) std::cout << ".BI \"\\-\\-" << troff(o.name) << " \" " << troff(o.metavar) << "\n";
  std::cout << ".BI \"\\-\\-out \" DIR\n[\\fIoptions\\fR]\n.SH DESCRIPTION\n";
  std::string desc = def.description;
  std::replace(desc.begin(), desc.end(), '\n', ' ');
  std::cout << troff(desc) << "\n.PP\nEvery stage shares one command line, one life cycle and one set of files in DIR: "
            << "DIR/" << troff(def.name) << ".log (the log), DIR/" << troff(def.name) << ".params.json (the effective parameters), "
            << "DIR/" << troff(def.name) << ".json (inputs with their sha256, results, outputs, wall time), written last; "
            << "outputs are written to a temporary name and renamed when complete.\n.SH OPTIONS\n";
  auto show = [](const StageOption& o) {
    std::cout << ".TP\n.B \\-\\-" << troff(o.name);
    if (!o.metavar.empty()) std::cout << " \\fI" << troff(o.metavar) << "\\fR";
    const std::string d = o.describe();
    std::cout << "\n"
              << troff(o.help) << (d.empty() ? "" : " [" + troff(d) + "]") << (o.required && o.name != "out" ? " (required)" : "") << "\n";
  };
  for (const auto& o : def.options) show(o);
  for (const auto& o : common_options()) show(o);
  const auto lines = param_help_lines(def);
  if (!lines.empty()) {
    std::cout << ".SH PARAMETERS\nThe JSON file of \\-\\-params (unknown keys and out\\-of\\-range values are errors):\n";
    for (const auto& l : lines) std::cout << ".TP\n" << troff(l) << "\n";
  }
  std::cout << ".SH EXIT STATUS\n0 ok, 1 usage or configuration error, 2 input I/O error, 3 numerical failure. Errors are one line on "
               "stderr naming the file or key and what is wrong.\n.SH SEE ALSO\n";
  const char* stages[] = {"phantom", "phases", "segment", "register", "voxelize", "simulate", "compare", "study"};
  std::string see;
  for (const char* st : stages)
    if (def.name != st) see += (see.empty() ? "" : ",\n") + std::string(".BR lungmps\\-") + st + " (1)";
  std::cout << see << "\n";
}

}  // namespace lungmps::stage_detail
