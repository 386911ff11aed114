# The node kit (find_package(cutbox) exports it as cutbox::node): a device node
# as pure logic around any device (cutbox/node/device_node.h), the device side
# of a gateway (cutbox/node/gateway.h) and the contract's node configuration
# (cutbox/node/contract.h). The simulators are built on it (host_tools/sim).
add_library(cutbox_node STATIC device_node.cc node_contract.cc)
target_include_directories(cutbox_node PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                              $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cutbox_node PUBLIC cutbox_drivers PRIVATE $<BUILD_INTERFACE:cutbox_warnings>)
set_target_properties(cutbox_node PROPERTIES EXPORT_NAME node)
install(DIRECTORY include/cutbox/node DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cutbox COMPONENT devel)
