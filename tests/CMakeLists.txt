find_package(GTest REQUIRED)
include(GoogleTest)


# Default paths for a test program; the environment variables of the same names override them.
function(lungmps_test_paths name)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    LUNGMPS_SHARED_DATA_DEFAULT="${LUNGMPS_SHARED_DATA}"
    LUNGMPS_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}"
    LUNGMPS_BIN_DIR_DEFAULT="${PROJECT_BINARY_DIR}/bin")
endfunction()

# The tests' own code is set-up and checks; what they measure runs in the libraries and stages (built
# as the project is, -O3 in Release). -O1 compiles them in half the time of -O3.
function(lungmps_test_optimisation target)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -O1)
  endif()
endfunction()

# Stage runs several pipeline tests share (tests/shared_runs.hpp): one setup test each,
# Fixture.<name>, that makes the run afresh before the tests that require it.
add_executable(lungmps_test_fixtures shared_runs_main.cpp)
lungmps_test_optimisation(lungmps_test_fixtures)
target_link_libraries(lungmps_test_fixtures PRIVATE GTest::gtest lungmps_warnings)
lungmps_test_paths(lungmps_test_fixtures)
add_dependencies(lungmps_test_fixtures lungmps-segment lungmps-voxelize)
foreach(run tcia_seed sample_ct_10mm)
  add_test(NAME Fixture.${run} COMMAND lungmps_test_fixtures ${run})
  set_tests_properties(Fixture.${run} PROPERTIES FIXTURES_SETUP ${run} LABELS pipeline PROCESSORS 1 TIMEOUT 300 ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
endforeach()

# lungmps_test(<name> LABEL <label> [TIMEOUT s] [PROCS n] SOURCES ... LIBS ... [FIXTURE <gtest filter> <fixture>]...)
# The tests a FIXTURE filter selects require that shared run (CTest runs its setup first).
function(lungmps_test name)
  cmake_parse_arguments(T "" "LABEL;TIMEOUT;PROCS" "SOURCES;LIBS;FIXTURE" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE GTest::gtest GTest::gtest_main lungmps_warnings ${T_LIBS})
  lungmps_test_optimisation(${name})
  lungmps_test_paths(${name})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  # One ctest slot each (PROCS n reserves n), with OpenMP's threads waiting passively (asleep at a
  # barrier, not spinning): the validation and pipeline tests run their solver on two threads but
  # spend much of their time one-threaded (segmentation, alignment, I/O, make), so two of them side by
  # side fill the two cores, and two OpenMP teams sharing them do not stall each other as spinning
  # ones do. On this 2-core machine the whole suite takes 440 s so, 609 s with two slots for each
  # such test.
  if(NOT T_PROCS)
    set(T_PROCS 1)
  endif()
  set(others "")
  while(T_FIXTURE)
    list(POP_FRONT T_FIXTURE filter fixture)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER ${filter}
      PROPERTIES LABELS ${T_LABEL} TIMEOUT ${T_TIMEOUT} PROCESSORS ${T_PROCS} ENVIRONMENT OMP_WAIT_POLICY=PASSIVE FIXTURES_REQUIRED ${fixture})
    string(APPEND others ":${filter}")
  endwhile()
  if(others)
    string(SUBSTRING "${others}" 1 -1 others)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${others}"
      PROPERTIES LABELS ${T_LABEL} TIMEOUT ${T_TIMEOUT} PROCESSORS ${T_PROCS} ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
      PROPERTIES LABELS ${T_LABEL} TIMEOUT ${T_TIMEOUT} PROCESSORS ${T_PROCS} ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
  endif()
endfunction()

find_package(VTK 9.1 REQUIRED COMPONENTS IOImage IOXML)
lungmps_test(unit_core_tests LABEL unit
  SOURCES unit/config_test.cpp unit/pipeline_util_test.cpp unit/grid_test.cpp unit/landmark_analysis_test.cpp unit/docs_test.cpp
  LIBS lungmps_stage lungmps_landmarks)
lungmps_test(unit_surfaces_tests LABEL unit
  SOURCES unit/mesh_metrics_test.cpp unit/reorient_test.cpp unit/plots_test.cpp
  LIBS lungmps_surfaces lungmps_segmentation VTK::IOImage)
lungmps_test(unit_compare_tests LABEL unit
  SOURCES unit/compare_ops_test.cpp unit/sim_summary_test.cpp unit/simulate_ops_test.cpp
  LIBS lungmps_compare lungmps_simulate)
lungmps_test(unit_segmentation_tests LABEL unit
  SOURCES unit/morphology_test.cpp unit/align_test.cpp unit/breathing_test.cpp
  LIBS lungmps_segmentation)
lungmps_test(validation_segmentation_tests LABEL validation
  SOURCES validation/segment_phantom_test.cpp validation/sample_ct_test.cpp
  LIBS lungmps_segmentation)
lungmps_test(pipeline_segment_tests LABEL pipeline TIMEOUT 600
  SOURCES pipeline/segment_data_test.cpp pipeline/segment_dicom_test.cpp
  LIBS lungmps_segmentation lungmps_stage
  FIXTURE "SegmentRealData.Tcia*" tcia_seed)
lungmps_test(unit_particles_tests LABEL unit
  SOURCES unit/particles_test.cpp unit/vtu_io_test.cpp
  LIBS lungmps_particles_io)
lungmps_test(pipeline_voxelize_tests LABEL pipeline
  SOURCES pipeline/voxelize_data_test.cpp
  LIBS lungmps_particles_io lungmps_segmentation)
lungmps_test(validation_solver_tests LABEL validation TIMEOUT 900
  SOURCES validation/solver_validation_test.cpp validation/target_surface_validation_test.cpp validation/target_surface_pull_test.cpp
  LIBS lungmps_verification)
lungmps_test(unit_scene_tests LABEL unit
  SOURCES unit/scene_test.cpp unit/registry_test.cpp unit/parts_physics_test.cpp unit/kernels_test.cpp unit/growth_test.cpp
  LIBS lungmps_solver)
lungmps_test(pipeline_simulate_tests LABEL pipeline TIMEOUT 600
  SOURCES pipeline/simulate_stage_test.cpp pipeline/simulate_real_data_test.cpp
  LIBS lungmps_particles_io lungmps_segmentation VTK::IOImage VTK::IOXML
  FIXTURE "SimulateStage.WarnsOfAnUnbalancedLoadOnAFreeBody:SimulateStage.Calibrate*" sample_ct_10mm)
lungmps_test(pipeline_aligned_tests LABEL pipeline TIMEOUT 900
  SOURCES pipeline/aligned_drive_test.cpp
  LIBS lungmps_segmentation lungmps_stage)
lungmps_test(pipeline_bad_input_tests LABEL pipeline TIMEOUT 600
  SOURCES pipeline/bad_input_corpus_test.cpp
  LIBS lungmps_segmentation lungmps_particles_io lungmps_solver)
lungmps_test(pipeline_cohort_tests LABEL pipeline TIMEOUT 900
  SOURCES pipeline/cohort_test.cpp pipeline/breathing_cycle_test.cpp
  LIBS lungmps_compare)
lungmps_test(pipeline_slurm_tests LABEL pipeline TIMEOUT 600
  SOURCES pipeline/slurm_test.cpp
  LIBS lungmps_stage)
lungmps_test(unit_fuzz_tests LABEL unit
  SOURCES unit/fuzz_regression_test.cpp
  LIBS lungmps_fuzz_entries)

# The C++ layout against .clang-format (skipped where clang-format 14 is not installed).
add_test(NAME Style.ClangFormat COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format.sh)
set_tests_properties(Style.ClangFormat PROPERTIES LABELS unit SKIP_RETURN_CODE 77 TIMEOUT 120)
