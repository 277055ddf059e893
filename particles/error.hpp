#pragma once
// Error kinds shared by every library and stage. Each maps to one exit code:
// 0 ok, 1 usage or configuration, 2 input I/O, 3 numerical failure.
#include <stdexcept>
#include <string>

namespace lungmps {

enum class ExitCode : int { ok = 0, usage = 1, input = 2, numerical = 3, interrupted = 130 };

class Error : public std::runtime_error {
 public:
  Error(ExitCode code, const std::string& what) : std::runtime_error(what), code_(code) {}
  ExitCode code() const { return code_; }

 private:
  ExitCode code_;
};

// Bad command line, bad parameter file, out-of-range value.
struct UsageError : Error {
  explicit UsageError(const std::string& w) : Error(ExitCode::usage, w) {}
};
// Unreadable, missing or malformed input file; input content that cannot be used.
struct InputError : Error {
  explicit InputError(const std::string& w) : Error(ExitCode::input, w) {}
};
// NaN, blow-up, a limit exceeded during a computation.
struct NumericalError : Error {
  explicit NumericalError(const std::string& w) : Error(ExitCode::numerical, w) {}
};

}  // namespace lungmps
