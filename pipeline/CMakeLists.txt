# Shared stage machinery (command line, parameters, logging, provenance, atomic output).
add_library(lungmps_pipeline STATIC
  log.cpp
  atomic_file.cpp
  sha256.cpp
  stage.cpp
  stage_options.cpp
  stage_help.cpp
  csv.cpp
  png.cpp
  landmark_analysis.cpp
)
target_include_directories(lungmps_pipeline PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
# Libraries where they do it: libcrypto's SHA-256 (sha256.cpp), cairo's PNG and drawing (png.cpp),
# librsvg to render the plots' SVG in process (svg_plot.cpp).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
pkg_check_modules(RSVG REQUIRED IMPORTED_TARGET librsvg-2.0)
target_link_libraries(lungmps_pipeline PUBLIC lungmps_particles PRIVATE OpenSSL::Crypto PkgConfig::CAIRO lungmps_warnings)

# One small main per stage.
# Each stage's manual page comes from its own option table (lungmps-<stage> --man), written beside
# the build and installed to share/man/man1.
set(LUNGMPS_MAN_DIR ${PROJECT_BINARY_DIR}/man/man1 CACHE INTERNAL "")
file(MAKE_DIRECTORY ${LUNGMPS_MAN_DIR})
function(lungmps_stage name src)
  add_executable(lungmps-${name} apps/${src})
  target_link_libraries(lungmps-${name} PRIVATE lungmps_pipeline lungmps_warnings ${ARGN})
  add_custom_command(TARGET lungmps-${name} POST_BUILD
                     COMMAND $<TARGET_FILE:lungmps-${name}> --man > ${LUNGMPS_MAN_DIR}/lungmps-${name}.1
                     COMMENT "manual page lungmps-${name}.1")
endfunction()

# Surfaces (.vtp) for ParaView: VTK at this output edge only.
find_package(VTK 9.1 REQUIRED COMPONENTS CommonCore CommonDataModel FiltersCore FiltersGeneral IOXML)
add_library(lungmps_surfaces STATIC surfaces.cpp svg_plot.cpp mesh_metrics.cpp)
target_link_libraries(lungmps_surfaces PUBLIC lungmps_pipeline PRIVATE ${VTK_LIBRARIES} PkgConfig::RSVG PkgConfig::CAIRO lungmps_warnings)

# What compare computes (warping, the pull-back field and labels, the CT similarity, extents,
# the run's stage summaries): library code with unit tests, the compare main thin over it.
add_library(lungmps_compare STATIC compare_ops.cpp run_files.cpp)
target_link_libraries(lungmps_compare PUBLIC lungmps_pipeline lungmps_segmentation PRIVATE lungmps_warnings)

# What compare reports (labels, surfaces, landmarks, tumor, phases, markers, the deformation's
# exports), over compare_ops and the surfaces.
add_library(lungmps_compare_report STATIC compare_report.cpp compare_motion.cpp compare_export.cpp)
target_link_libraries(lungmps_compare_report PUBLIC lungmps_compare lungmps_surfaces PRIVATE lungmps_warnings)

# What simulate reports of a run (per-label motion, materials, the target loads)
# ... and what it computes before and around the solver: the target fields, the load calibration,
# the run driver (frames, samples, the watches), each with unit tests.
add_library(lungmps_sim_summary STATIC sim_summary.cpp target_fields.cpp calibration.cpp run_driver.cpp state_vtu.cpp)
target_link_libraries(lungmps_sim_summary PUBLIC lungmps_solver lungmps_segmentation PRIVATE lungmps_particles_io lungmps_warnings)

# The global alignment of start and end labels (lungmps-align) and its file, which simulate reads.
add_library(lungmps_alignment STATIC alignment.cpp)
target_link_libraries(lungmps_alignment PUBLIC lungmps_pipeline lungmps_segmentation PRIVATE lungmps_warnings)
lungmps_stage(align align_main.cpp lungmps_alignment)

lungmps_stage(phantom phantom_main.cpp lungmps_segmentation)
lungmps_stage(phases phases_main.cpp lungmps_itk)
lungmps_stage(segment segment_main.cpp lungmps_segmentation)
lungmps_stage(register register_main.cpp lungmps_segmentation)
lungmps_stage(voxelize voxelize_main.cpp lungmps_segmentation lungmps_particles_io)
lungmps_stage(simulate simulate_main.cpp lungmps_alignment lungmps_sim_summary lungmps_solver lungmps_particles_io lungmps_segmentation)
lungmps_stage(compare compare_main.cpp lungmps_compare_report lungmps_particles_io)
# lungmps-study's cases.
add_library(lungmps_study_cases STATIC study_cases.cpp)
target_link_libraries(lungmps_study_cases PUBLIC lungmps_pipeline lungmps_verification lungmps_surfaces lungmps_particles_io PRIVATE lungmps_warnings)
lungmps_stage(study study_main.cpp lungmps_study_cases)
