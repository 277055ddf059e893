# The stages' libraries, one per folder, each using only what its layer may use:
#   stage/     the life cycle every stage shares (options, help, logging, atomic files, provenance, CSV)
#   report/    pictures: plots (SVG rendered to PNG in process) and PNG images with annotations
#   compare/   what compare computes and reports; VTK surfaces at this output edge only
#   simulate/  what simulate needs around the solver (target fields, calibration, the run driver,
#              the state as a ParaView file, the alignment file)
#   study/     lungmps-study's cases
#   apps/      one thin main per stage (files in, files out)

# stage/: libcrypto's SHA-256 for the summaries' input hashes.
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(lungmps_stage STATIC stage/log.cpp stage/atomic_file.cpp stage/sha256.cpp stage/stage.cpp stage/stage_options.cpp
                                 stage/stage_help.cpp stage/csv.cpp)
target_include_directories(lungmps_stage PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(lungmps_stage PUBLIC lungmps_particles PRIVATE OpenSSL::Crypto lungmps_warnings)

# report/: cairo draws and writes PNG, librsvg renders the plots' SVG.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
pkg_check_modules(RSVG REQUIRED IMPORTED_TARGET librsvg-2.0)
add_library(lungmps_report STATIC report/png.cpp report/svg_plot.cpp)
target_link_libraries(lungmps_report PUBLIC lungmps_stage PRIVATE PkgConfig::RSVG PkgConfig::CAIRO lungmps_warnings)

# One small main per stage.
# Each stage's manual page comes from its own option table (lungmps-<stage> --man), written beside
# the build and installed to share/man/man1.
set(LUNGMPS_MAN_DIR ${PROJECT_BINARY_DIR}/man/man1 CACHE INTERNAL "")
file(MAKE_DIRECTORY ${LUNGMPS_MAN_DIR})
function(lungmps_stage name src)
  add_executable(lungmps-${name} apps/${src})
  target_link_libraries(lungmps-${name} PRIVATE lungmps_stage lungmps_warnings ${ARGN})
  add_custom_command(TARGET lungmps-${name} POST_BUILD
                     COMMAND $<TARGET_FILE:lungmps-${name}> --man > ${LUNGMPS_MAN_DIR}/lungmps-${name}.1
                     COMMENT "manual page lungmps-${name}.1")
endfunction()

# compare/: surfaces (.vtp) for ParaView and their metrics, VTK at this output edge only.
find_package(VTK 9.1 REQUIRED COMPONENTS CommonCore CommonDataModel FiltersCore FiltersGeneral IOXML)
add_library(lungmps_surfaces STATIC compare/surfaces.cpp compare/mesh_metrics.cpp)
target_link_libraries(lungmps_surfaces PUBLIC lungmps_report PRIVATE ${VTK_LIBRARIES} lungmps_warnings)

# compare/: what the landmark error is made of (Eigen only), and what compare computes (warping, the
# pull-back field and labels, the CT similarity, extents, the run's stage summaries): library code
# with unit tests.
add_library(lungmps_landmarks STATIC compare/landmark_analysis.cpp)
target_link_libraries(lungmps_landmarks PUBLIC lungmps_particles Eigen3::Eigen PRIVATE lungmps_warnings)
add_library(lungmps_compare STATIC compare/compare_ops.cpp compare/run_files.cpp)
target_link_libraries(lungmps_compare PUBLIC lungmps_stage lungmps_landmarks lungmps_segmentation PRIVATE lungmps_warnings)

# compare/: what compare reports (labels, surfaces, landmarks, tumor, phases, markers, the
# deformation's exports), over compare_ops and the surfaces.
add_library(lungmps_compare_report STATIC compare/compare_report.cpp compare/compare_motion.cpp compare/compare_export.cpp
                                          compare/compare_stage.cpp)
target_link_libraries(lungmps_compare_report PUBLIC lungmps_compare lungmps_surfaces PRIVATE lungmps_warnings)

# simulate/: what simulate reports of a run and computes before and around the solver (the target
# fields, the load calibration, the run driver, the state as a ParaView file), each with unit tests;
# and the alignment file lungmps-align writes and simulate reads.
add_library(lungmps_simulate STATIC simulate/sim_summary.cpp simulate/target_fields.cpp simulate/calibration.cpp simulate/run_driver.cpp
                                    simulate/state_vtu.cpp)
target_link_libraries(lungmps_simulate PUBLIC lungmps_solver lungmps_segmentation PRIVATE lungmps_particles_io lungmps_warnings)
add_library(lungmps_alignment STATIC simulate/alignment.cpp)
target_link_libraries(lungmps_alignment PUBLIC lungmps_stage lungmps_segmentation PRIVATE lungmps_warnings)

# study/: lungmps-study's cases.
add_library(lungmps_study STATIC study/study_cases.cpp study/study_runs.cpp)
target_link_libraries(lungmps_study PUBLIC lungmps_stage lungmps_verification lungmps_surfaces lungmps_particles_io PRIVATE lungmps_warnings)

lungmps_stage(align align_main.cpp lungmps_alignment)
lungmps_stage(predict predict_main.cpp lungmps_alignment)
lungmps_stage(phantom phantom_main.cpp lungmps_segmentation)
lungmps_stage(phases phases_main.cpp lungmps_itk)
lungmps_stage(segment segment_main.cpp lungmps_segmentation lungmps_report)
lungmps_stage(register register_main.cpp lungmps_segmentation)
lungmps_stage(voxelize voxelize_main.cpp lungmps_segmentation lungmps_particles_io)
lungmps_stage(simulate simulate_main.cpp lungmps_alignment lungmps_simulate lungmps_solver lungmps_particles_io lungmps_segmentation)
lungmps_stage(compare compare_main.cpp lungmps_compare_report lungmps_particles_io)
lungmps_stage(study study_main.cpp lungmps_study)
