cmake_minimum_required(VERSION 3.25)
project(cutbox VERSION 0.1.0 LANGUAGES CXX)

# cutbox: firmware of a haptic shared-control cutting box (Rahal et al., IROS 2019).
# Layers (DESIGN.md): firmware (pure) <- drivers, rtos_shim (OS) <- host_tools, tests.
# The dependency rule is enforced by the link graph below: cutbox_firmware links
# nothing but Eigen, so an OS include in firmware/ has no target to come from.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(CUTBOX_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(CUTBOX_UBSAN_ONLY "Build with UBSan only (runs under user-mode-linux)" OFF)
option(CUTBOX_BUILD_TESTS "Build the tests" ON)
option(CUTBOX_BUILD_BENCH "Build the benchmarks" ON)
# Warnings are errors in the project's own presets and CI (CMakePresets.json
# turns this on), not in a user's or a packager's build: another compiler or
# optimisation level may warn where this one does not, and that must not stop
# a build of released sources.
option(CUTBOX_WERROR "Treat compiler warnings in the project's own code as errors" OFF)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
# AES-128-CMAC of authenticated frames (drivers/mac_nettle.cc): Debian's nettle-dev.
find_package(PkgConfig REQUIRED)
pkg_check_modules(NETTLE REQUIRED IMPORTED_TARGET nettle)
# Command lines (rtos_shim/command_line.h) and JSON of every tool: Debian's
# libcli11-dev and nlohmann-json3-dev, both header-only.
find_package(CLI11 2.1 REQUIRED CONFIG)
find_package(nlohmann_json 3.9 REQUIRED CONFIG)

# Warnings for the project's own code only (an interface target each project
# target links privately, so third-party headers are not judged); errors with
# CUTBOX_WERROR.
add_library(cutbox_warnings INTERFACE)
target_compile_options(cutbox_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
  -Wdouble-promotion -Wswitch -Wswitch-enum -Wnon-virtual-dtor -Wold-style-cast
  -Wcast-align -Wnull-dereference $<$<BOOL:${CUTBOX_WERROR}>:-Werror>)

if(CUTBOX_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(CUTBOX_UBSAN_ONLY)
  add_compile_options(-fsanitize=undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=undefined)
endif()

add_subdirectory(firmware)
add_subdirectory(drivers)
add_subdirectory(rtos_shim)
add_subdirectory(host_tools)
add_subdirectory(config)  # the data in the build tree and in an install (rtos_shim/data_dir.h)

# Install: the daemon and the tools a cell, a bench and an integrator use
# (not the benchmarks, the fuzz replays or the tests); the node kit and its
# CMake package (drivers/node); the data (config/CMakeLists.txt).
install(TARGETS cutbox cutbox-param cutbox-keys cutbox-console cutbox-sim cutbox-record cutbox-conformance
                cutbox-dbc cutbox-frames cutbox-busload cutbox-law cutbox-faults cutbox-trial cutbox-replay
                cutbox-soak cutbox-demo
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
# The Python tools on PATH: links into share/cutbox/host_tools, where they find
# their modules as they do in the source tree.
foreach(link "cutbox-doctor=doctor/cutbox-doctor" "cutbox-analyze=analysis/cutbox-analyze"
             "cutbox-monitor=monitor/cutbox-monitor")
  string(REPLACE "=" ";" link_parts "${link}")
  list(GET link_parts 0 link_name)
  list(GET link_parts 1 link_target)
  install(CODE "file(MAKE_DIRECTORY \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}\")
file(CREATE_LINK \"../${CMAKE_INSTALL_DATADIR}/cutbox/host_tools/${link_target}\"
     \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}/${link_name}\" SYMBOLIC)
message(STATUS \"Installing: \$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}/${link_name} -> ${link_target}\")"
          COMPONENT runtime)
endforeach()

# The CMake package of the node kit: find_package(cutbox) gives cutbox::node
# (with cutbox::drivers, cutbox::firmware); examples/gateway uses it.
include(CMakePackageConfigHelpers)
install(TARGETS cutbox_firmware cutbox_drivers cutbox_node EXPORT cutboxTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel)
set(cutbox_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/cutbox)
install(EXPORT cutboxTargets NAMESPACE cutbox:: DESTINATION ${cutbox_cmake_dir} COMPONENT devel)
configure_package_config_file(config/cutbox-config.cmake.in ${CMAKE_BINARY_DIR}/cutbox-config.cmake
                              INSTALL_DESTINATION ${cutbox_cmake_dir})
write_basic_package_version_file(${CMAKE_BINARY_DIR}/cutbox-config-version.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/cutbox-config.cmake ${CMAKE_BINARY_DIR}/cutbox-config-version.cmake
        DESTINATION ${cutbox_cmake_dir} COMPONENT devel)

include(config/package.cmake)

if(CUTBOX_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
