# The compiled closest-point search of the trial metrics (native/closest_pieces.cc),
# a shared library that cutbox_analysis/metrics.py loads with ctypes from
# <build>/lib (or $CUTBOX_LIB_DIR); without it the metrics use the numpy search,
# which gives the same results, slower. Not with the sanitizers: a library built
# with them cannot be loaded into an uninstrumented python3.
if(NOT CUTBOX_SANITIZE)
  add_library(cutbox_closest MODULE native/closest_pieces.cc)
  set_target_properties(cutbox_closest PROPERTIES
    LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib
    CXX_VISIBILITY_PRESET hidden)
  # The same bits as the numpy search: no fused multiply-add contraction.
  target_compile_options(cutbox_closest PRIVATE -ffp-contract=off)
  # The library names the source it was built from (SHA-256): metrics.py loads
  # only a library built from the closest_pieces.cc beside it, never a stale one.
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS native/closest_pieces.cc)
  file(SHA256 ${CMAKE_CURRENT_SOURCE_DIR}/native/closest_pieces.cc closest_source_sha256)
  target_compile_definitions(cutbox_closest PRIVATE CUTBOX_CLOSEST_SOURCE_SHA256="${closest_source_sha256}")
  target_link_libraries(cutbox_closest PRIVATE cutbox_warnings)
endif()
