#pragma once
// SHA-256 of files for provenance (each stage summary lists its inputs with their hashes).
#include <cstdint>
#include <string>

namespace lungmps {

std::string sha256_hex(const void* data, std::size_t n);
// Hash of a file, or of a folder (its regular files, sorted by name, hashed as name + content).
std::string sha256_path(const std::string& path);

}  // namespace lungmps
