#include "pipeline/stage/stage.hpp"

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
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/sha256.hpp"
#include "pipeline/stage/stage_internal.hpp"

namespace lungmps {

namespace fs = std::filesystem;
using namespace stage_detail;

const std::string& StageContext::arg(const std::string& opt) const {
  auto it = args_.find(opt);
  if (it == args_.end()) throw UsageError("--" + opt + " is required (see --help)");
  return it->second;
}

std::string StageContext::arg_or(const std::string& opt, const std::string& def) const {
  auto it = args_.find(opt);
  return it == args_.end() ? def : it->second;
}

void StageContext::add_input(const std::string& role, const std::string& path) {
  if (!fs::exists(path)) throw InputError(path + ": no such file or folder (" + role + ")");
  inputs.push_back({{"role", role}, {"path", fs::absolute(path).string()}, {"sha256", sha256_path(path)}});
}

void StageContext::add_output(const std::string& name) { outputs.push_back(name); }

namespace {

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
