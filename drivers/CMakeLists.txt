# drivers: the OS side of I/O (SocketCAN ports, the parameter flash store).
# May use OS headers; links firmware for the frame and parameter types.
# The A/B parameter store (docs/param_image.md).
add_library(cutbox_drivers STATIC
  param_store.cc)
target_include_directories(cutbox_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_drivers PUBLIC cutbox_firmware PRIVATE cutbox_warnings)

# The Port interface, the SocketCAN FD port and the in-process LoopbackPort
# (docs/daemon.md).
target_sources(cutbox_drivers PRIVATE
  os_error.cc
  file_bytes.cc
  socketcan_port.cc
  loopback_port.cc
  mac_nettle.cc
  key_store.cc)
target_link_libraries(cutbox_drivers PRIVATE PkgConfig::NETTLE)
