#pragma once
// Checkpoints: one visit function walks a simulation's exact state in either direction, so what is
// written and what is read cannot drift apart (Simulation::visit, Integrator::visit), and the frame
// of a checkpoint file: the simulation's bytes, then the caller's trailer (the run driver's JSON).
// Plain byte buffers: the caller stores them (the solver touches no file).
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "particles/error.hpp"

namespace lungmps::solver {

class Archive {
 public:
  Archive() = default;                                         // writes into bytes()
  explicit Archive(const std::vector<char>& in) : in_(&in) {}  // reads from `in`
  bool loading() const { return in_ != nullptr; }
  template <typename T>
  void value(T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (!loading()) {
      const char* p = reinterpret_cast<const char*>(&v);
      out_.insert(out_.end(), p, p + sizeof(T));
      return;
    }
    need(sizeof(T));
    std::memcpy(&v, in_->data() + at_, sizeof(T));
    at_ += sizeof(T);
  }
  void array(std::vector<double>& v) {
    std::uint64_t n = v.size();
    value(n);
    if (!loading()) {
      const char* p = reinterpret_cast<const char*>(v.data());
      out_.insert(out_.end(), p, p + v.size() * sizeof(double));
      return;
    }
    if (n > (in_->size() - at_) / sizeof(double)) throw InputError("checkpoint: truncated");
    v.resize(n);
    std::memcpy(v.data(), in_->data() + at_, n * sizeof(double));
    at_ += n * sizeof(double);
  }
  const std::vector<char>& bytes() const { return out_; }
  std::size_t position() const { return at_; }

 private:
  void need(std::size_t k) const {
    if (at_ + k > in_->size()) throw InputError("checkpoint: truncated");
  }
  const std::vector<char>* in_ = nullptr;
  std::size_t at_ = 0;
  std::vector<char> out_;
};

// A checkpoint file: 8 bytes of the simulation's length, its bytes, then the trailer.
std::vector<char> frame_checkpoint(const std::vector<char>& sim, const std::string& trailer);
// The two parts again; `source` names the file in errors ("<source>: truncated checkpoint").
std::pair<std::vector<char>, std::string> unframe_checkpoint(const std::vector<char>& file, const std::string& source);

}  // namespace lungmps::solver
