#include "pipeline/stage.hpp"

#include <fcntl.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <csignal>
#include <iostream>
#include <sstream>

#include "lungmps_version.hpp"
#include "particles/error.hpp"
#include "particles/proc_status.hpp"
#include "particles/stop.hpp"
#include "pipeline/atomic_file.hpp"
#include "pipeline/sha256.hpp"

namespace lungmps {

namespace fs = std::filesystem;

const std::string& StageContext::arg(const std::string& opt) const {
  auto it = args_.find(opt);
  if (it == args_.end()) throw UsageError("--" + opt + " is required (see --help)");
  return it->second;
}

std::string StageContext::arg_or(const std::string& opt, const std::string& def) const {
  auto it = args_.find(opt);
  return it == args_.end() ? def : it->second;
}

namespace {
const nlohmann::json& option_value(const nlohmann::json& options, const std::string& opt) {
  const auto it = options.find(opt);
  if (it == options.end() || it->is_null()) throw UsageError("--" + opt + " is required (see --help)");
  return *it;
}
}  // namespace

double StageContext::number(const std::string& opt) const { return option_value(options, opt).get<double>(); }
long StageContext::integer(const std::string& opt) const { return option_value(options, opt).get<long>(); }
std::vector<double> StageContext::numbers(const std::string& opt) const { return option_value(options, opt).get<std::vector<double>>(); }
std::vector<long> StageContext::integers(const std::string& opt) const { return option_value(options, opt).get<std::vector<long>>(); }
std::string StageContext::text(const std::string& opt) const { return option_value(options, opt).get<std::string>(); }

StageOption StageOption::flag(std::string name, std::string help) {
  StageOption o{std::move(name), "", std::move(help)};
  o.type = OptionType::flag;
  return o;
}
StageOption StageOption::number(std::string name, std::string metavar, std::string help, nlohmann::json def, Range r) {
  StageOption o{std::move(name), std::move(metavar), std::move(help)};
  o.type = OptionType::number;
  o.def = std::move(def);
  o.range = r;
  return o;
}
StageOption StageOption::integer(std::string name, std::string metavar, std::string help, nlohmann::json def, long lo, long hi) {
  StageOption o{std::move(name), std::move(metavar), std::move(help)};
  o.type = OptionType::integer;
  o.def = std::move(def);
  o.range = Range::closed(double(lo), double(hi));
  return o;
}
StageOption StageOption::numbers(std::string name, std::string metavar, std::string help, std::size_t count, Range r) {
  StageOption o{std::move(name), std::move(metavar), std::move(help)};
  o.type = OptionType::numbers;
  o.count = count;
  o.range = r;
  return o;
}
StageOption StageOption::integers(std::string name, std::string metavar, std::string help, long lo, long hi) {
  StageOption o{std::move(name), std::move(metavar), std::move(help)};
  o.type = OptionType::integers;
  o.range = Range::closed(double(lo), double(hi));
  return o;
}
StageOption StageOption::choice(std::string name, std::string metavar, std::string help, std::string def,
                                std::vector<std::string> choices) {
  StageOption o{std::move(name), std::move(metavar), std::move(help)};
  o.type = OptionType::choice;
  o.def = std::move(def);
  o.choices = std::move(choices);
  return o;
}

std::string StageOption::describe() const {
  auto integer_range = [&] {
    const bool any_hi = range.hi >= 1e299;
    return "[" + std::to_string(long(range.lo)) + ", " + (any_hi ? std::string("inf)") : std::to_string(long(range.hi)) + "]");
  };
  std::string d;
  switch (metavar.empty() ? OptionType::flag : type) {
    case OptionType::flag: return "";
    case OptionType::text: d = "text"; break;
    case OptionType::number: d = "number in " + range.str(); break;
    case OptionType::integer: d = "integer in " + integer_range(); break;
    case OptionType::numbers:
      d = (count ? std::to_string(count) + " numbers" : std::string("numbers")) +
          (range.lo <= -1e299 && range.hi >= 1e299 ? "" : " in " + range.str());
      break;
    case OptionType::integers: d = "integers in " + integer_range(); break;
    case OptionType::choice: {
      d = "one of ";
      for (std::size_t i = 0; i < choices.size(); ++i) d += (i ? ", " : "") + choices[i];
      break;
    }
  }
  if (!def.is_null()) d += ", default " + (def.is_string() ? def.get<std::string>() : def.dump());
  return d;
}

void StageContext::add_input(const std::string& role, const std::string& path) {
  if (!fs::exists(path)) throw InputError(path + ": no such file or folder (" + role + ")");
  inputs.push_back({{"role", role}, {"path", fs::absolute(path).string()}, {"sha256", sha256_path(path)}});
}

void StageContext::add_output(const std::string& name) { outputs.push_back(name); }

std::vector<double> parse_number_list(const std::string& opt, const std::string& text, std::size_t n) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      std::size_t used = 0;
      const double d = std::stod(item, &used);
      if (used != item.size() || !std::isfinite(d)) throw std::invalid_argument(item);
      v.push_back(d);
    } catch (const std::exception&) { throw UsageError("--" + opt + ": '" + item + "' is not a number"); }
  }
  if (n && v.size() != n) throw UsageError("--" + opt + ": expected " + std::to_string(n) + " comma-separated numbers, got '" + text + "'");
  return v;
}

namespace {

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

// Every parameter with its type, default and range, from the stage's own reader run on no file.
std::vector<std::string> param_help_lines(const StageDef& def) {
  if (!def.read_params) return {};
  nlohmann::json empty = nlohmann::json::object();
  ConfigReader r(empty, "defaults");
  def.read_params(r);
  return r.help_lines();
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

void parse_args(const StageDef& def, int argc, char** argv, std::map<std::string, std::string>& args) {
  std::vector<StageOption> all = def.options;
  for (const auto& o : common_options()) all.push_back(o);
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0) throw UsageError("unexpected argument '" + a + "' (options start with --; see --help)");
    std::string name = a.substr(2), value;
    const auto eq = name.find('=');
    bool has_value = false;
    if (eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    const StageOption* opt = nullptr;
    for (const auto& o : all)
      if (o.name == name) opt = &o;
    if (!opt) throw UsageError("unknown option --" + name + " (see --help)");
    if (!opt->metavar.empty() && !has_value) {
      if (i + 1 >= argc) throw UsageError("--" + name + " needs a value (" + opt->metavar + ")");
      value = argv[++i];
    } else if (opt->metavar.empty() && has_value) {
      throw UsageError("--" + name + " takes no value");
    }
    if (args.count(name)) throw UsageError("--" + name + " given twice");
    args[name] = value;
  }
}

// An option's text as the command line gives it, as the JSON value its type reads.
nlohmann::json cli_value(const StageOption& o, const std::string& text) {
  const std::string& name = o.name;
  auto whole = [&](double v) {
    if (v != std::floor(v)) throw UsageError("--" + name + ": '" + text + "' is not a whole number");
    return long(v);
  };
  switch (o.metavar.empty() ? OptionType::flag : o.type) {
    case OptionType::flag: return true;
    case OptionType::text:
    case OptionType::choice: return text;
    case OptionType::number: return parse_number_list(name, text, 1)[0];
    case OptionType::integer: return whole(parse_number_list(name, text, 1)[0]);
    case OptionType::numbers: return parse_number_list(name, text, o.count);
    case OptionType::integers: {
      nlohmann::json a = nlohmann::json::array();
      for (double v : parse_number_list(name, text)) a.push_back(whole(v));
      return a;
    }
  }
  return text;
}

// The text form of a value from the --params file's "options" (what StageContext::arg returns).
std::string option_text(const nlohmann::json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return "";
  if (v.is_array()) {
    std::string t;
    for (const auto& e : v) t += (t.empty() ? "" : ",") + option_text(e);
    return t;
  }
  if (v.is_number_integer()) return std::to_string(v.get<long>());
  std::ostringstream o;
  o.precision(17);
  o << v.get<double>();
  return o.str();
}

// Every stage option read by its type from the command line over the --params file's "options"
// (the command line wins): the effective options, null where an option has neither a value nor a
// default. Unknown names in the file's "options", wrong types and values out of range fail here,
// before anything is created.
nlohmann::json read_options(const StageDef& def, std::map<std::string, std::string>& args, const nlohmann::json& from_file,
                            const std::string& file) {
  nlohmann::json doc = from_file.is_null() ? nlohmann::json::object() : from_file;
  if (!doc.is_object()) throw UsageError(file + ": \"options\" must be an object of stage options");
  std::string names;
  for (const auto& o : def.options) names += (names.empty() ? "" : ", ") + o.name;
  for (auto it = doc.begin(); it != doc.end();) {
    const bool known = std::any_of(def.options.begin(), def.options.end(), [&](const StageOption& o) { return o.name == it.key(); });
    if (!known)
      throw UsageError(file + ": \"options\": " + it.key() + " is not an option of lungmps-" + def.name + " (options: " + names + ")");
    it = it->is_null() ? doc.erase(it) : std::next(it);  // null: not given (as the effective file writes it)
  }
  for (const auto& o : def.options) {
    const auto it = args.find(o.name);
    if (it != args.end()) doc[o.name] = cli_value(o, it->second);
  }
  ConfigReader r(doc, from_file.is_null() ? std::string("command line") : "command line (or " + file + " \"options\")");
  r.set_key_prefix("--");
  nlohmann::json eff = nlohmann::json::object();
  for (const auto& o : def.options) {
    const auto& n = o.name;
    const bool given = r.has(n);
    if (given && !args.count(n)) args[n] = option_text(doc[n]);
    if (!given && o.def.is_null()) {
      eff[n] = o.metavar.empty() ? nlohmann::json(false) : nlohmann::json(nullptr);
      continue;
    }
    const long lo = long(std::max(o.range.lo, -9.0e18)), hi = long(std::min(o.range.hi, 9.0e18));
    switch (o.metavar.empty() ? OptionType::flag : o.type) {
      case OptionType::flag: eff[n] = r.boolean(n, false); break;
      case OptionType::text: eff[n] = r.text(n, o.def.is_null() ? "" : o.def.get<std::string>()); break;
      case OptionType::choice: eff[n] = r.choice(n, o.def.is_null() ? "" : o.def.get<std::string>(), o.choices); break;
      case OptionType::number: eff[n] = r.number(n, o.def.is_null() ? 0.0 : o.def.get<double>(), o.range); break;
      case OptionType::integer: eff[n] = r.integer(n, o.def.is_null() ? 0 : o.def.get<long>(), lo, hi); break;
      case OptionType::numbers: eff[n] = r.numbers(n, {}, o.count, o.range); break;
      case OptionType::integers: eff[n] = r.integers(n, {}, lo, hi); break;
    }
    if (o.metavar.empty() && !given) args.erase(n);  // a flag is given only when set
    if (o.metavar.empty() && given && !eff[n].get<bool>()) args.erase(n);
  }
  r.finish();
  return eff;
}

class DirLock {
 public:
  DirLock(const fs::path& p, bool force) : path_(p) {
    fd_ = ::open(p.c_str(), O_CREAT | O_EXCL | O_WRONLY, 0644);
    if (fd_ < 0) {
      if (!force)
        throw UsageError(p.parent_path().string() + ": another run holds " + p.filename().string() +
                         " (a run in progress, or one that was killed; use --force to run anyway)");
      fd_ = ::open(p.c_str(), O_CREAT | O_WRONLY | O_TRUNC, 0644);
    }
    const std::string pid = std::to_string(::getpid()) + "\n";
    if (fd_ >= 0 && ::write(fd_, pid.data(), pid.size()) < 0) { /* the lock still holds */
    }
  }
  ~DirLock() {
    if (fd_ >= 0) ::close(fd_);
    std::error_code ec;
    fs::remove(path_, ec);
  }

 private:
  fs::path path_;
  int fd_ = -1;
};

void on_signal(int) { request_stop(); }

}  // namespace

int run_stage(const StageDef& def, int argc, char** argv) {
  Logger log;
  StageContext ctx(def.name, log);
  std::string cmdline;
  for (int i = 0; i < argc; ++i) cmdline += (i ? " " : "") + std::string(argv[i]);
  int code = 0;
  try {
    parse_args(def, argc, argv, ctx.args());
    if (ctx.has("help")) {
      print_help(def);
      return 0;
    }
    if (ctx.has("man")) {
      print_man(def);
      return 0;
    }
    if (ctx.has("version")) {
      std::cout << "lungmps-" << def.name << " " << LUNGMPS_VERSION << "\n";
      return 0;
    }
    if (ctx.has("log-level")) log.set_level(parse_log_level(ctx.arg("log-level")));
    if (ctx.has("threads")) {
      const auto t = parse_number_list("threads", ctx.arg("threads"), 1)[0];
      if (t < 1 || t > 1024 || t != std::floor(t)) throw UsageError("--threads: must be an integer in [1, 1024]");
      omp_set_num_threads(int(t));
    }
    ctx.threads = omp_get_max_threads();

    // Options and parameters are validated before anything is created.
    nlohmann::json pdoc = nlohmann::json::object();
    std::string psource = "defaults";
    if (ctx.has("params")) {
      psource = ctx.arg("params");
      pdoc = read_json_file(psource);
    }
    if (!pdoc.is_object()) throw UsageError(psource + ": must hold a JSON object of parameters");
    nlohmann::json file_options = nullptr;
    if (pdoc.contains("options")) {
      file_options = pdoc["options"];
      pdoc.erase("options");
    }
    ctx.options = read_options(def, ctx.args(), file_options, psource);
    ConfigReader reader(pdoc, psource);
    if (def.read_params) def.read_params(reader);
    reader.finish();
    ctx.params = reader.effective();
    ctx.params["options"] = ctx.options;
    bool query = false;
    for (const auto& q : def.query_flags) query = query || ctx.has(q);
    if (!query)
      for (const auto& o : def.options)
        if (o.required && !ctx.has(o.name)) throw UsageError("--" + o.name + " is required (see --help)");
    if (!ctx.has("out") && !query) throw UsageError("--out is required (see --help)");
    for (const auto& q : def.query_flags)
      if (ctx.has(q)) {
        if (ctx.has("out")) throw UsageError("--" + q + " writes nothing: leave out --out");
        def.query(ctx);
        return 0;
      }

    ctx.out = ctx.arg("out");
    std::error_code ec;
    fs::create_directories(ctx.out, ec);
    if (ec || !fs::is_directory(ctx.out)) throw InputError(ctx.out.string() + ": cannot create the output folder");
    DirLock lock(ctx.out / ("." + def.name + ".lock"), ctx.has("force"));
    // A stale summary would tell a Makefile the stage is complete: remove it first.
    fs::remove(ctx.output(def.name + ".json"), ec);
    log.open_file(ctx.output(def.name + ".log").string());
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    const std::string started = iso_time_now();
    log.info("lungmps-" + def.name + " " + LUNGMPS_VERSION + ", started " + started);
    log.info("command: " + cmdline);
    log.info("threads: " + std::to_string(ctx.threads));
    if (ctx.has("params")) ctx.add_input("params", ctx.arg("params"));
    write_json_atomic(ctx.output(def.name + ".params.json"), ctx.params);

    def.run(ctx);

    const double wall = log.elapsed_s();
    const long peak_kb = proc_status_kb("VmHWM");  // the process's peak resident set
    nlohmann::json summary = {
        {"stage", def.name},      {"version", LUNGMPS_VERSION}, {"command", cmdline},   {"started", started},
        {"wall_time_s", wall},    {"threads", ctx.threads},     {"inputs", ctx.inputs}, {"parameters", def.name + ".params.json"},
        {"outputs", ctx.outputs}, {"results", ctx.results}};
    if (peak_kb > 0) summary["peak_resident_mb"] = double(peak_kb) / 1024.0;
    write_json_atomic(ctx.output(def.name + ".json"), summary);
    log.info("done in " + std::to_string(wall) + " s" +
             (peak_kb > 0 ? ", peak memory " + std::to_string(peak_kb / 1024) + " MB" : std::string()) + "; summary " +
             ctx.output(def.name + ".json").string());
  } catch (const Error& e) {
    log.error(e.what());
    code = int(e.code());
  } catch (const std::bad_alloc&) {
    log.error("out of memory");
    code = int(ExitCode::numerical);
  } catch (const std::exception& e) {
    log.error(std::string("unexpected failure: ") + e.what());
    code = int(ExitCode::input);
  }
  return code;
}

}  // namespace lungmps
