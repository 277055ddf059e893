#pragma once
// Captures what third-party libraries print on the process's stderr (ITK, GDCM, MetaIO, the NIfTI
// library and VTK write warnings there, from C and C++) while a reader runs, so that a stage's
// stderr keeps its one-line-per-error contract. The captured text is handed to the caller, which
// may put it in an error message or a debug log. Not thread-safe: use around file reading only.
// Off in the fuzz build (LUNGMPS_FUZZING), where a crash report must not be captured.
#include <unistd.h>

#include <cstdio>
#include <iostream>
#include <string>

namespace lungmps {

class StderrCapture {
 public:
  StderrCapture() {
#ifdef LUNGMPS_FUZZING
    return;  // a sanitizer's or libFuzzer's report must reach the real stderr
#endif
    std::fflush(stderr);
    std::cerr.flush();
    file_ = std::tmpfile();
    if (!file_) return;
    saved_ = ::dup(2);
    if (saved_ < 0 || ::dup2(::fileno(file_), 2) < 0) {
      if (saved_ >= 0) ::close(saved_);
      saved_ = -1;
    }
  }
  ~StderrCapture() { release(); }
  StderrCapture(const StderrCapture&) = delete;
  StderrCapture& operator=(const StderrCapture&) = delete;

  // Restores stderr and returns what was printed meanwhile (at most `max_chars`).
  std::string release(std::size_t max_chars = 4096) {
    std::string text;
    if (saved_ >= 0) {
      std::fflush(stderr);
      std::cerr.flush();
      ::dup2(saved_, 2);
      ::close(saved_);
      saved_ = -1;
      std::rewind(file_);
      char buf[1024];
      std::size_t n;
      while (text.size() < max_chars && (n = std::fread(buf, 1, sizeof buf, file_)) > 0) text.append(buf, n);
      if (text.size() > max_chars) text.resize(max_chars);
    }
    if (file_) {
      std::fclose(file_);
      file_ = nullptr;
    }
    return text;
  }

  // The first non-empty line of a captured text, for a one-line message.
  static std::string first_line(const std::string& text) {
    std::size_t b = 0;
    while (b < text.size()) {
      std::size_t e = text.find('\n', b);
      if (e == std::string::npos) e = text.size();
      std::string l = text.substr(b, e - b);
      while (!l.empty() && (l.back() == '\r' || l.back() == ' ')) l.pop_back();
      if (!l.empty()) return l;
      b = e + 1;
    }
    return "";
  }

 private:
  std::FILE* file_ = nullptr;
  int saved_ = -1;
};

}  // namespace lungmps
