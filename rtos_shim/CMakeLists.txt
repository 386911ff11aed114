# rtos_shim: time and scheduling (monotonic clock, 1 kHz periodic wait, RT setup,
# cycle statistics) and the daemon's composition root.
# The loop library and the daemon `cutbox` (docs/daemon.md).
add_library(cutbox_rtos_shim STATIC
  clock.cc
  latency_histogram.cc
  periodic_loop.cc
  rt_setup.cc
  sd_notify.cc
  stop_signal.cc
  box_cycle.cc
  box_loop.cc
  link_kind.cc
  session.cc)
target_include_directories(cutbox_rtos_shim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_rtos_shim PUBLIC cutbox_drivers PRIVATE cutbox_warnings)

# The daemon (build/bin/cutbox): its command line, its start-up steps and its
# exit report (nlohmann-json, written after the loop). It boots from a parameter
# image (--image, compiled by cutbox-param) or a store (--store): no TOML reader.
add_executable(cutbox cutbox_main.cc daemon_options.cc daemon_start.cc loop_report.cc)
target_link_libraries(cutbox PRIVATE cutbox_rtos_shim cutbox_cli nlohmann_json::nlohmann_json cutbox_warnings)

# The command-line conventions of the daemon and every host tool (CLI11), and the
# commit --version names: rtos_shim/version.cmake rewrites version_generated.cc
# at each build only when the commit changed.
set(CUTBOX_GIT_COMMIT "" CACHE STRING "The commit --version names (empty: git describe of the source tree)")
set(cutbox_version_cc ${CMAKE_CURRENT_BINARY_DIR}/version_generated.cc)
add_custom_target(cutbox_version
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${cutbox_version_cc}
          -DTEXT_OUT=${CMAKE_BINARY_DIR}/share/cutbox/commit
          -DCOMMIT=${CUTBOX_GIT_COMMIT} -P ${CMAKE_CURRENT_SOURCE_DIR}/version.cmake
  BYPRODUCTS ${cutbox_version_cc} ${CMAKE_BINARY_DIR}/share/cutbox/commit
  VERBATIM)
add_library(cutbox_cli STATIC command_line.cc data_dir.cc ${cutbox_version_cc})
add_dependencies(cutbox_cli cutbox_version)
target_include_directories(cutbox_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_cli PUBLIC cutbox_firmware CLI11::CLI11 PRIVATE cutbox_warnings)
