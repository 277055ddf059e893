#include "pipeline/stage/atomic_file.hpp"

#include <unistd.h>

#include <fstream>

#include "particles/error.hpp"

namespace lungmps {

namespace fs = std::filesystem;

AtomicFile::AtomicFile(fs::path final_path) : final_(std::move(final_path)) {
  tmp_ = final_.parent_path() / (".tmp-" + std::to_string(::getpid()) + "-" + final_.filename().string());
}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    std::error_code ec;
    fs::remove(tmp_, ec);
  }
}

void AtomicFile::commit() {
  std::error_code ec;
  if (!fs::exists(tmp_, ec)) throw InputError(final_.string() + ": nothing was written");
  fs::rename(tmp_, final_, ec);
  if (ec) throw InputError(final_.string() + ": cannot rename the finished file into place (" + ec.message() + ")");
  committed_ = true;
}

void write_text_atomic(const fs::path& path, const std::string& text) {
  AtomicFile f(path);
  {
    std::ofstream o(f.tmp(), std::ios::binary);
    if (!o) throw InputError(path.string() + ": cannot write");
    o << text;
    o.flush();
    if (!o) throw InputError(path.string() + ": write failed (disk full?)");
  }
  f.commit();
}

void write_json_atomic(const fs::path& path, const nlohmann::json& j) { write_text_atomic(path, j.dump(2) + "\n"); }

}  // namespace lungmps
