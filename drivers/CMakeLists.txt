# drivers: the OS side of I/O (SocketCAN ports, the parameter flash store).
# May use OS headers; links firmware for the frame and parameter types.
# The A/B parameter store (docs/param_image.md).
add_library(cutbox_drivers STATIC
  param_store.cc)
target_include_directories(cutbox_drivers PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
                                                 $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/cutbox/drivers>)
target_link_libraries(cutbox_drivers PUBLIC cutbox_firmware PRIVATE $<BUILD_INTERFACE:cutbox_warnings>)
set_target_properties(cutbox_drivers PROPERTIES EXPORT_NAME drivers)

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
install(FILES file_bytes.h key_store.h loopback_port.h mac_nettle.h os_error.h param_store.h port.h socketcan_port.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cutbox/drivers COMPONENT devel)

add_subdirectory(node)  # the node kit: cutbox_node
