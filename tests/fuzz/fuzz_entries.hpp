#pragma once
// One entry per reader or parser that takes a user's file: the libFuzzer targets (make fuzz) call
// them with arbitrary bytes, and unit_fuzz_tests replays the seeds and every input a fuzzer ever
// crashed on (tests/fuzz/regressions/<target>/) through the same functions.
//
// An entry returns true when the input was accepted, false when it was refused with a lungmps
// error (the one-line refusal a stage prints). Anything else (another exception, a crash, a
// sanitizer report) is a bug: the entry lets it escape, so that the fuzzer reports it.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace lungmps::fuzz {

using Entry = bool (*)(const std::uint8_t* data, std::size_t size);

bool scene_json(const std::uint8_t* data, std::size_t size);   // read_json_file + read_scene
bool params_json(const std::uint8_t* data, std::size_t size);  // read_json_file + a stage's ConfigReader
bool vtu(const std::uint8_t* data, std::size_t size);          // read_particles_vtu, read_points_vtu
bool csv(const std::uint8_t* data, std::size_t size);          // landmark, marker and trajectory CSV
bool image(const std::uint8_t* data, std::size_t size);        // read_ct / read_labels (first byte: format)

// The targets by name (fuzz_<name> executables, regression folders).
const std::map<std::string, Entry>& entries();

// Writes a small valid seed corpus, one folder per target, under `dir`; returns the file count.
int write_seeds(const std::string& dir);

}  // namespace lungmps::fuzz
