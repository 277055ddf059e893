# Segmentation and image I/O: the only library that includes ITK headers (image_io.cpp, itk_ops.cpp).
find_package(ITK 5.2 REQUIRED COMPONENTS
  ITKCommon ITKIOImageBase ITKIOGDCM ITKIONIFTI ITKIOMeta ITKIONRRD
  ITKConnectedComponents ITKDistanceMap ITKLabelMap ITKSmoothing ITKImageGrid)
include(${ITK_USE_FILE})

add_library(lungmps_segmentation STATIC
  image_io.cpp
  itk_ops.cpp
  phantom.cpp
  morphology.cpp
  segment_lungs.cpp
  metrics.cpp
)
target_include_directories(lungmps_segmentation PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(lungmps_segmentation PUBLIC lungmps_particles PRIVATE ${ITK_LIBRARIES} lungmps_warnings)
