# firmware: pure logic. No OS, no heap, no exceptions, no RTTI. Links Eigen only.

set(CUTBOX_GEN_DIR ${CMAKE_BINARY_DIR}/generated)
set(CUTBOX_PARAMS_SCHEMA ${PROJECT_SOURCE_DIR}/config/params.toml)
set(CUTBOX_PARAMS_GEN ${PROJECT_SOURCE_DIR}/host_tools/params/gen_params.py)

# The parameter struct, defaults, ranges and validate() come from config/params.toml.
# Debian's /usr/bin/python3 has tomllib (3.11); a python3 on PATH may be another one.
if(EXISTS /usr/bin/python3)
  set(CUTBOX_PYTHON /usr/bin/python3)
else()
  set(CUTBOX_PYTHON ${Python3_EXECUTABLE})
endif()
set(CUTBOX_PYTHON ${CUTBOX_PYTHON} PARENT_SCOPE)

add_custom_command(
  OUTPUT ${CUTBOX_GEN_DIR}/cutbox/params_generated.h ${CUTBOX_GEN_DIR}/params_generated.cc
  COMMAND ${CUTBOX_PYTHON} ${CUTBOX_PARAMS_GEN} --schema ${CUTBOX_PARAMS_SCHEMA}
          --header ${CUTBOX_GEN_DIR}/cutbox/params_generated.h
          --source ${CUTBOX_GEN_DIR}/params_generated.cc
  DEPENDS ${CUTBOX_PARAMS_SCHEMA} ${CUTBOX_PARAMS_GEN}
  COMMENT "Generating the parameter struct from config/params.toml"
  VERBATIM)

add_library(cutbox_firmware STATIC
  src/auth.cc  # frame MACs through an injected AES-CMAC
  src/core.cc
  src/envelope.cc  # the safety envelope of a cell image (docs/envelope.md)
  src/law.cc
  src/limits.cc
  src/param_image.cc  # the parameter image (docs/param_image.md)
  src/profiles.cc  # constraint profiles (CONTROL_SPEC 8)
  src/protocol.cc
  src/box.cc
  src/node_codec.cc
  ${CUTBOX_GEN_DIR}/params_generated.cc)
target_include_directories(cutbox_firmware PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CUTBOX_GEN_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cutbox_firmware PUBLIC Eigen3::Eigen PRIVATE $<BUILD_INTERFACE:cutbox_warnings>)
target_compile_options(cutbox_firmware PRIVATE -fno-exceptions -fno-rtti)
# Eigen must never allocate in firmware; fixed-size types only.
target_compile_definitions(cutbox_firmware PUBLIC EIGEN_NO_AUTOMATIC_RESIZING)
set_target_properties(cutbox_firmware PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME firmware)
# The node kit's headers include the protocol, the codec and the parameters.
install(DIRECTORY include/cutbox DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT devel)
install(FILES ${CUTBOX_GEN_DIR}/cutbox/params_generated.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cutbox
        COMPONENT devel)
