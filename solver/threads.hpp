#pragma once
// The team size of the solver's steps, chosen by measurement. On a machine whose cores are shared
// with other work, an OpenMP team waits at every barrier for the member that shares its core, and
// one thread can run faster than the full team (lungmps-bench, "loaded machine"). The tuner times
// each step, in windows of at least kWindowSteps steps and kWindowS seconds on the team size in
// use; after a wait of `gap` windows it runs a probe (kProbeSteps steps and kProbeS seconds at
// least) on the other size (one thread <-> the full team) and keeps whichever is faster per step
// (the other must win by kMargin). A probe that loses doubles the wait (1, 2, 4, .. kMaxGap
// windows); one that wins resets it; a window kSlower times slower than the best window since the
// last switch (the machine got busy, or idle again) probes at once. On an idle machine one thread never wins, so after its first
// windows the tuner probes once every kMaxGap windows: under 1 % of the steps' time. Results do not
// depend on the team size: the pair loop's slabs are fixed at set-up and every sum is over fixed
// blocks (state.hpp), so a run is bit-identical whatever the tuner chose.
#include <algorithm>

namespace lungmps::solver {

class ThreadTuner {
 public:
  static constexpr int kWindowSteps = 4, kProbeSteps = 2, kMaxGap = 64;
  static constexpr double kWindowS = 0.25, kProbeS = 0.1, kMargin = 0.05, kSlower = 1.5;

  explicit ThreadTuner(int max_threads = 1) { reset(max_threads); }
  // A new full team (the caller's thread count changed): measurements start again.
  void reset(int max_threads);
  // Off: every step on the full team (a fixed thread count; the bench's rows).
  void set_enabled(bool on) { enabled_ = on; }
  bool enabled() const { return enabled_ && max_ > 1; }
  // The team size for the next step.
  int threads() const { return !enabled() ? max_ : probing_ ? other() : cur_; }
  // After a step that ran on threads(): its wall time (s).
  void record(double seconds);
  int max_threads() const { return max_; }
  long steps_on_one() const { return steps_one_; }
  long steps_on_full() const { return steps_full_; }
  long switches() const { return switches_; }

 private:
  int other() const { return cur_ == 1 ? max_ : 1; }
  int max_ = 1, cur_ = 1;
  bool enabled_ = true, probing_ = false;
  int n_ = 0;       // steps in the current window or probe
  double sum_ = 0;  // their wall time (s)
  double last_window_ = 0;
  double best_window_ = 0;         // the fastest window's mean step since the last switch (0: none)
  int gap_ = 1, since_probe_ = 0;  // windows to wait before the next probe; windows since the last
  long steps_one_ = 0, steps_full_ = 0, switches_ = 0;
};

}  // namespace lungmps::solver
