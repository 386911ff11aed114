# The process-wide allocation counter (alloc_counter.h), shared by cutbox-soak
# and tests/unit/alloc_test.cc and loop_alloc_test.cc: an OBJECT library, so its
# malloc/new always replace the C library's. Not with the sanitizers, which
# replace the allocator themselves.
if(NOT CUTBOX_SANITIZE)
  add_library(cutbox_alloc_counter OBJECT alloc_counter.cc)
  target_include_directories(cutbox_alloc_counter PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
  target_link_libraries(cutbox_alloc_counter PRIVATE cutbox_warnings)
endif()
