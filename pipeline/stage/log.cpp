#include "pipeline/stage/log.hpp"

#include <unistd.h>

#include <cstdio>
#include <ctime>
#include <iostream>

#include "particles/error.hpp"

namespace lungmps {

LogLevel parse_log_level(const std::string& s) {
  if (s == "error") return LogLevel::error;
  if (s == "warn") return LogLevel::warn;
  if (s == "info") return LogLevel::info;
  if (s == "debug") return LogLevel::debug;
  throw UsageError("--log-level: '" + s + "' is not known (known: error, warn, info, debug)");
}

std::string iso_time_now() {
  std::time_t t = std::time(nullptr);
  char buf[64];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S%z", std::localtime(&t));
  return buf;
}

Logger::Logger() : tty_(isatty(STDERR_FILENO)), start_(std::chrono::steady_clock::now()) {
  last_progress_ = start_ - std::chrono::hours(1);
}

void Logger::open_file(const std::string& path) {
  std::lock_guard<std::mutex> g(mu_);
  file_.open(path, std::ios::out | std::ios::trunc);
}

double Logger::elapsed_s() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }

void Logger::log(LogLevel l, const std::string& msg) {
  if (l > level_) return;
  static const char* names[] = {"error", "warn", "info", "debug"};
  std::lock_guard<std::mutex> g(mu_);
  char stamp[32];
  std::snprintf(stamp, sizeof stamp, "[%8.2fs] ", elapsed_s());
  const std::string line = std::string(stamp) + (l == LogLevel::info ? "" : std::string(names[int(l)]) + ": ") + msg;
  if (progress_open_) {
    std::cerr << "\n";
    progress_open_ = false;
  }
  std::cerr << line << std::endl;
  if (file_) file_ << line << std::endl;
}

void Logger::progress(double fraction, const std::string& what) {
  if (level_ < LogLevel::info) return;
  std::lock_guard<std::mutex> g(mu_);
  const auto now = std::chrono::steady_clock::now();
  const double el = elapsed_s();
  // The ETA is the rate since this task's first progress call (not since the stage started: the
  // set-up before the loop would count as its first fraction, 40-130 times too long at step 1). A
  // fraction below the last one is a new task.
  if (!progress_clock_ || fraction < progress_f_last_) {
    progress_clock_ = true;
    progress_t0_ = el;
    progress_f0_ = fraction;
  }
  progress_f_last_ = fraction;
  const double since = std::chrono::duration<double>(now - last_progress_).count();
  const bool done = fraction >= 1.0;
  if (!done && since < (tty_ ? 0.25 : 5.0)) return;
  last_progress_ = now;
  char buf[256];
  const double df = fraction - progress_f0_, dt = el - progress_t0_;
  if (df > 1e-6 && dt > 0.05 && !done) {
    const double eta = dt * (1 - fraction) / df;
    std::snprintf(buf, sizeof buf, "%5.1f%% %s, elapsed %.1f s, ETA %.1f s", 100 * fraction, what.c_str(), el, eta);
  } else {
    std::snprintf(buf, sizeof buf, "%5.1f%% %s, elapsed %.1f s", 100 * fraction, what.c_str(), el);
  }
  if (tty_) {
    std::cerr << "\r" << buf << "   " << std::flush;
    progress_open_ = !done;
    if (done) std::cerr << "\n";
  } else {
    std::cerr << buf << std::endl;
  }
  if (file_) file_ << buf << std::endl;
}

}  // namespace lungmps
