# Fuzz entries for every reader of a user's file (fuzz_entries.hpp). The entries and the seed
# writer are a library used by unit_fuzz_tests (normal build) and, with -DLUNGMPS_FUZZ=ON and clang,
# by one libFuzzer executable per target (make fuzz).
add_library(lungmps_fuzz_entries STATIC entries.cpp entries_image.cpp seeds.cpp)
target_include_directories(lungmps_fuzz_entries PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lungmps_fuzz_entries PUBLIC lungmps_solver lungmps_particles_io lungmps_segmentation lungmps_stage
                      PRIVATE lungmps_warnings)
target_compile_definitions(lungmps_fuzz_entries PRIVATE LUNGMPS_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")

add_executable(lungmps-fuzz-seeds seeds_main.cpp)
target_link_libraries(lungmps-fuzz-seeds PRIVATE lungmps_fuzz_entries)

set(LUNGMPS_FUZZ_TARGETS scene_json params_json vtu csv image PARENT_SCOPE)
if(LUNGMPS_FUZZ)
  foreach(t scene_json params_json vtu csv image)
    add_executable(fuzz_${t} fuzz_main.cpp)
    target_compile_definitions(fuzz_${t} PRIVATE LUNGMPS_FUZZ_ENTRY=${t})
    target_link_libraries(fuzz_${t} PRIVATE lungmps_fuzz_entries)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  endforeach()
endif()
