#pragma once
// Outputs are written under a temporary name in the same folder and renamed when complete, so a
// killed or failed stage never leaves a file that looks complete.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace lungmps {

class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path final_path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  // The temporary path keeps the final file name as its suffix ("x.nii.gz" -> ".tmp-PID-x.nii.gz")
  // so that writers that choose a format by extension still work.
  const std::filesystem::path& tmp() const { return tmp_; }
  const std::filesystem::path& final_path() const { return final_; }
  void commit();  // rename tmp -> final; throws InputError on failure

 private:
  std::filesystem::path final_, tmp_;
  bool committed_ = false;
};

void write_text_atomic(const std::filesystem::path& path, const std::string& text);
void write_json_atomic(const std::filesystem::path& path, const nlohmann::json& j);

}  // namespace lungmps

namespace lungmps {
// Runs writer(tmp_path) and renames the result into place only when the writer returned.
template <typename Writer>
void write_atomic(const std::filesystem::path& path, Writer&& writer) {
  AtomicFile f(path);
  writer(f.tmp().string());
  f.commit();
}
}  // namespace lungmps
