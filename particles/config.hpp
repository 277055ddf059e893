#pragma once
// Typed, validated reading of JSON configuration (stage parameter files and scene files).
//
// A ConfigReader walks one JSON object. Every key is read with its type, default and allowed
// range; units belong in the key names (youngs_modulus_pa). What was read, defaults included, is
// recorded as the effective configuration, written back beside the outputs. finish() rejects any
// key that was not read, naming it and listing the known keys, so a typo is an error.
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace lungmps {

struct Range {
  double lo = -1e300, hi = 1e300;
  bool lo_open = false, hi_open = false;
  static Range any() { return {}; }
  static Range closed(double a, double b) { return {a, b, false, false}; }
  static Range half_open(double a, double b) { return {a, b, false, true}; }  // a <= x < b
  static Range open(double a, double b) { return {a, b, true, true}; }
  static Range positive() { return {0, 1e300, true, false}; }  // x > 0
  static Range non_negative() { return {0, 1e300, false, false}; }
  bool contains(double x) const;
  std::string str() const;
};

class ConfigReader {
 public:
  // `source` names the file ("scene.json"); the object read is the whole document.
  ConfigReader(const nlohmann::json& doc, std::string source);

  double number(const std::string& key, double def, Range r, const std::string& help = "");
  double required_number(const std::string& key, Range r, const std::string& help = "");
  long integer(const std::string& key, long def, long lo, long hi, const std::string& help = "");
  bool boolean(const std::string& key, bool def, const std::string& help = "");
  std::string choice(const std::string& key, const std::string& def, const std::vector<std::string>& choices, const std::string& help = "");
  std::string text(const std::string& key, const std::string& def, const std::string& help = "");
  std::string required_text(const std::string& key, const std::string& help = "");
  std::vector<double> numbers(const std::string& key, const std::vector<double>& def, std::size_t n, Range r, const std::string& help = "");
  std::vector<long> integers(const std::string& key, const std::vector<long>& def, long lo, long hi, const std::string& help = "");

  bool has(const std::string& key) const;
  // A nested object (an empty one when absent and not required).
  ConfigReader child(const std::string& key, bool required = false);
  // An array of objects; each element is read by its own reader.
  std::vector<ConfigReader> children(const std::string& key, bool required = false);
  // The keys of a nested object whose keys are names (e.g. "materials": {"lung": {...}}).
  std::vector<std::string> keys() const;

  // Throws UsageError naming the first unknown key and the known ones.
  void finish() const;
  // The whole effective document (shared by every reader of one file).
  const nlohmann::json& effective() const;
  // "key (type, default, range): help" lines for --help.
  std::vector<std::string> help_lines() const;
  std::string where(const std::string& key) const;  // "scene.json: materials.lung.poisson_ratio"
  [[noreturn]] void fail(const std::string& key, const std::string& what) const;
  // Keys named with a prefix in messages ("--" for command-line options: "command line: --spacing-mm ...").
  void set_key_prefix(const std::string& prefix) { sh_->prefix = prefix; }

 private:
  struct Shared {
    nlohmann::json doc;  // the document read (children point into it)
    nlohmann::json effective = nlohmann::json::object();
    std::vector<std::string> help;
    std::string source;
    std::string prefix;
  };
  ConfigReader(const nlohmann::json* obj, std::shared_ptr<Shared> sh, std::string path);
  const nlohmann::json* get(const std::string& key);
  void record(const std::string& key, const nlohmann::json& value, const std::string& type, const std::string& help);
  nlohmann::json& eff_node() const;

  const nlohmann::json* obj_;
  std::shared_ptr<Shared> sh_;
  std::string path_;  // json pointer to this object, "" for the root
  std::vector<std::string> read_;
};

// Parses a JSON file (// comments allowed); a missing file throws InputError, a malformed one
// UsageError, both naming it.
nlohmann::json read_json_file(const std::string& path);

}  // namespace lungmps
