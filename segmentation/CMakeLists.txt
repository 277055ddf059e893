# Segmentation and image I/O. ITK headers are included by four translation units only
# (image_io.cpp, image_phases.cpp, itk_ops.cpp, register.cpp), which form lungmps_itk with rtstruct.cpp and rtstruct_write.cpp (GDCM only); the rest is plain C++ on lungmps volumes.
find_package(ZLIB REQUIRED)
find_package(ITK 5.2 REQUIRED COMPONENTS
  ITKCommon ITKIOImageBase ITKIOGDCM ITKIONIFTI ITKIOMeta ITKIONRRD
  ITKConnectedComponents ITKDistanceMap ITKLabelMap ITKSmoothing ITKImageGrid
  ITKPDEDeformableRegistration ITKImageIntensity ITKDisplacementField)

# The image-file checks ITK's readers let through (no ITK).
add_library(lungmps_image_files STATIC image_files.cpp)
target_include_directories(lungmps_image_files PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(lungmps_image_files PUBLIC lungmps_particles PRIVATE ZLIB::ZLIB lungmps_warnings)

# RTSTRUCT reading and writing (rtstruct.cpp, rtstruct_write.cpp) use GDCM, the DICOM library ITK itself reads through, directly.
find_package(GDCM REQUIRED)

if(LUNGMPS_FUZZ)
  # Debian's ITK headers accept g++ only (itk_compiler_detection.h), so the clang fuzz build links
  # the g++-built lungmps_itk of the normal build (make fuzz builds it first). ITK itself is not
  # instrumented either way; our own checks (image_files.cpp) are.
  set(LUNGMPS_ITK_LIB "${PROJECT_SOURCE_DIR}/build/segmentation/liblungmps_itk.a" CACHE FILEPATH
      "liblungmps_itk.a built by g++ (the normal build), for the clang fuzz build")
  if(NOT EXISTS ${LUNGMPS_ITK_LIB})
    message(FATAL_ERROR "${LUNGMPS_ITK_LIB} is missing: build the normal tree first (make build)")
  endif()
  add_library(lungmps_itk STATIC IMPORTED GLOBAL)
  set_target_properties(lungmps_itk PROPERTIES IMPORTED_LOCATION ${LUNGMPS_ITK_LIB})
  target_link_libraries(lungmps_itk INTERFACE lungmps_image_files lungmps_particles ${ITK_LIBRARIES} gdcmMSFF gdcmDSED)
else()
  include(${ITK_USE_FILE})
  add_library(lungmps_itk STATIC image_io.cpp image_phases.cpp itk_ops.cpp register.cpp rtstruct.cpp rtstruct_write.cpp)
  target_include_directories(lungmps_itk PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(lungmps_itk PUBLIC lungmps_image_files lungmps_particles PRIVATE ${ITK_LIBRARIES} lungmps_warnings)
  target_include_directories(lungmps_itk SYSTEM PRIVATE ${GDCM_INCLUDE_DIRS})
  target_link_libraries(lungmps_itk PRIVATE gdcmMSFF gdcmDSED)
endif()

add_library(lungmps_segmentation STATIC
  phantom.cpp
  morphology.cpp
  segment_lungs.cpp
  segment_lung_box.cpp
  lung_split.cpp
  metrics.cpp
  align.cpp
  align_fit.cpp
  breathing.cpp
)
target_include_directories(lungmps_segmentation PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(lungmps_segmentation PUBLIC lungmps_itk lungmps_particles PRIVATE Eigen3::Eigen lungmps_warnings)
