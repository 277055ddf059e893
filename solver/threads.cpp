#include "solver/threads.hpp"

namespace lungmps::solver {

void ThreadTuner::reset(int max_threads) {
  max_ = std::max(1, max_threads);
  cur_ = max_;
  probing_ = false;
  n_ = 0;
  sum_ = 0;
  gap_ = 1;
  since_probe_ = 0;
  best_window_ = 0;
}

void ThreadTuner::record(double seconds) {
  (threads() == 1 ? steps_one_ : steps_full_) += 1;
  if (!enabled()) return;
  sum_ += seconds;
  ++n_;
  if (probing_) {
    if (n_ < kProbeSteps || sum_ < kProbeS) return;
    const double probe = sum_ / n_;
    probing_ = false;
    since_probe_ = 0;
    if (probe < (1 - kMargin) * last_window_) {
      cur_ = other();
      ++switches_;
      gap_ = 1;
      best_window_ = 0;
    } else {
      gap_ = std::min(kMaxGap, 2 * gap_);
    }
  } else {
    if (n_ < kWindowSteps || sum_ < kWindowS) return;
    last_window_ = sum_ / n_;
    const bool slower = best_window_ > 0 && last_window_ > kSlower * best_window_;
    if (best_window_ == 0 || last_window_ < best_window_) best_window_ = last_window_;
    probing_ = ++since_probe_ >= gap_ || slower;
  }
  n_ = 0;
  sum_ = 0;
}

}  // namespace lungmps::solver
