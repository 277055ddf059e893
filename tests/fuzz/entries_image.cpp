// The image loader front end (read_ct, read_labels) as a fuzz entry. The first byte picks the
// format by file name, as a user's file name does; the rest is the file.
#include "fuzz_entries.hpp"
#include "particles/error.hpp"
#include "segmentation/image_io.hpp"

namespace lungmps::fuzz {

std::string as_file(const std::uint8_t* data, std::size_t size, const std::string& ext);

bool image(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return false;
  static const char* exts[] = {".nii", ".nii.gz", ".mha", ".nrrd"};
  const std::string path = as_file(data + 1, size - 1, exts[data[0] % 4]);
  bool ok = false;
  try {
    (void)seg::read_ct(path);
    ok = true;
  } catch (const Error&) {}
  try {
    (void)seg::read_labels(path);
    ok = true;
  } catch (const Error&) {}
  return ok;
}

}  // namespace lungmps::fuzz
