# rtos_shim: time and scheduling (monotonic clock, 1 kHz periodic wait, RT setup,
# cycle statistics) and the daemon's composition root.
# --- SocketCAN + loop (issue 3): the loop library and the daemon `cutbox`.
add_library(cutbox_rtos_shim STATIC
  clock.cc
  latency_histogram.cc
  periodic_loop.cc
  rt_setup.cc
  sd_notify.cc
  stop_signal.cc
  box_cycle.cc
  box_loop.cc
  loop_report.cc
  link_kind.cc
  session.cc)
target_include_directories(cutbox_rtos_shim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_rtos_shim PUBLIC cutbox_drivers PRIVATE cutbox_warnings)

# The daemon (build/bin/cutbox). It links the TOML parameter source reader of
# host_tools for --params (init only; the loop never touches it).
add_executable(cutbox cutbox_main.cc)
target_link_libraries(cutbox PRIVATE cutbox_rtos_shim cutbox_params_host cutbox_warnings)
