#pragma once
// Logging for stages: every line goes to stderr and to DIR/<stage>.log. stdout stays clean.
#include <chrono>
#include <fstream>
#include <mutex>
#include <string>

namespace lungmps {

enum class LogLevel { error = 0, warn = 1, info = 2, debug = 3 };
LogLevel parse_log_level(const std::string& s);  // throws UsageError

class Logger {
 public:
  Logger();
  void open_file(const std::string& path);
  void set_level(LogLevel l) { level_ = l; }
  void log(LogLevel l, const std::string& msg);
  void error(const std::string& m) { log(LogLevel::error, m); }
  void warn(const std::string& m) { log(LogLevel::warn, m); }
  void info(const std::string& m) { log(LogLevel::info, m); }
  void debug(const std::string& m) { log(LogLevel::debug, m); }
  // A progress line: fraction done in [0,1], with an ETA from the rate since the task's first
  // progress call (a smaller fraction than the last starts a new task). On a terminal it rewrites
  // one line; in the log file (and on a non-terminal stderr) it is written at most every few seconds.
  void progress(double fraction, const std::string& what);
  double elapsed_s() const;

 private:
  std::mutex mu_;
  std::ofstream file_;
  LogLevel level_ = LogLevel::info;
  bool tty_ = false;
  bool progress_open_ = false;
  std::chrono::steady_clock::time_point start_, last_progress_;
  bool progress_clock_ = false;                                     // the ETA's clock has started
  double progress_t0_ = 0, progress_f0_ = 0, progress_f_last_ = 0;  // s, fraction at its start, last fraction
};

std::string iso_time_now();

}  // namespace lungmps
