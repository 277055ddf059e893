// libFuzzer main of one target: LUNGMPS_FUZZ_ENTRY names the entry (fuzz_entries.hpp).
#include "fuzz_entries.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  (void)lungmps::fuzz::LUNGMPS_FUZZ_ENTRY(data, size);
  return 0;
}
