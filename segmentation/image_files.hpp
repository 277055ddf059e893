#pragma once
// Checks of image files that ITK's readers let through: a NIfTI header that is not one (ITK then
// falls back to Analyze and reads garbage), a NIfTI or MetaImage file whose data are shorter than
// its header promises (ITK fills the rest silently), a corrupt gzip stream. No ITK here.
#include <cstdint>
#include <string>

namespace lungmps::seg {

// Before ITK reads a header: throws InputError naming `path` when a MetaImage header is not
// strictly valid (ITK's MetaIO crashes, loops or opens a garbage file name on some that are not).
void check_image_header(const std::string& path);

// Throws InputError naming `path` when the file cannot hold `payload_bytes` bytes of voxel data
// after its header (the size ITK computes from the header). Formats it does not know are passed.
void check_image_file(const std::string& path, std::uint64_t payload_bytes);

}  // namespace lungmps::seg
