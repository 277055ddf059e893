// Typed stage options (pipeline/stage.hpp): their builders, the values a stage body reads, and
// their reading from the command line and the --params file's "options".
#include <algorithm>
#include <cmath>
#include <sstream>

#include "particles/error.hpp"
#include "pipeline/stage/stage_internal.hpp"

namespace lungmps {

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

}  // namespace

namespace stage_detail {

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

}  // namespace stage_detail
}  // namespace lungmps
