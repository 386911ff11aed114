# cutbox-faults: the fault-injection matrix in simulated time (docs/fault_matrix.md
# with --markdown). matrix: the rig, a row, its judging and the self-check;
# report: the table, the markdown and the JSON; rows_<family>: the rows of one
# fault family each.
cutbox_tool(cutbox-faults
  cutbox_faults_main.cc
  matrix.cc
  report.cc
  rows_auth.cc
  rows_frames.cc
  rows_limits.cc
  rows_nodes.cc
  rows_params.cc
  rows_requests.cc
  rows_teleop.cc
  rows_timing.cc)
target_link_libraries(cutbox-faults PRIVATE cutbox_bus_tools cutbox_sim cutbox_rtos_shim cutbox_drivers cutbox_bus_load)
