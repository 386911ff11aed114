# Simulated time: the closed loop (Core + plants + operator), the device nodes as
# pure logic (with their link keys and MAC), and the one rig (sim::Bench: the box,
# both nodes, loopback ports and the daemon's own cycle), and a simulated flash
# that loses power on command (the store's power-cut tests, the fault matrix).
add_library(cutbox_sim STATIC
  closed_loop.cc
  device_node.cc
  bench.cc
  mem_block_device.cc)
target_include_directories(cutbox_sim PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_link_libraries(cutbox_sim PUBLIC cutbox_node cutbox_firmware cutbox_plant cutbox_drivers cutbox_rtos_shim
                      PRIVATE cutbox_warnings)
