#pragma once
// A process-wide stop request, set by SIGINT/SIGTERM in the stage driver and polled by long
// loops (the solver checkpoints and stops cleanly when it is set).
#include <atomic>

namespace lungmps {

inline std::atomic<bool>& stop_flag() {
  static std::atomic<bool> flag{false};
  return flag;
}
inline void request_stop() { stop_flag().store(true); }
inline bool stop_requested() { return stop_flag().load(std::memory_order_relaxed); }

}  // namespace lungmps
