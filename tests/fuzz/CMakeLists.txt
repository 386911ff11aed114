# Fuzz targets: the frame decoder with its E2E check, the parameter
# image parser and the A/B store reader, Box::step() driven by arbitrary
# frame sequences with the output invariants asserted every cycle, and the
# whole rig (host_tools/sim/bench.h: the daemon's cycle, both device nodes)
# under lost and corrupted frames, late cycles, bus faults and nodes switched off.
#
# Every build (g++ or clang) gets a regression runner per target,
# fuzz_<target>_regress, that runs the committed seed corpus
# (tests/fuzz/corpus/<target>/) through the same harness; ctest label unit,
# so the invariants also run under the asan-ubsan preset.
#
# With clang and -DCUTBOX_FUZZ=ON the libFuzzer binaries fuzz_<target> are
# built too (-fsanitize=fuzzer,address,undefined). For coverage feedback the
# libraries under test must be instrumented as well: configure with
# CMAKE_CXX_FLAGS=-fsanitize=fuzzer-no-link and CUTBOX_SANITIZE=ON, which is
# what host_tools/fuzz/run-fuzz does.
option(CUTBOX_FUZZ "Build the libFuzzer targets (clang only)" OFF)

set(cutbox_fuzz_targets frame param_image box bench)
set(cutbox_fuzz_libs_frame cutbox_firmware)
set(cutbox_fuzz_libs_param_image cutbox_firmware cutbox_drivers cutbox_sim)  # sim: the simulated flash
# box: the TEST keys and Nettle's CMAC (the box verifies and seals frames).
set(cutbox_fuzz_libs_box cutbox_firmware cutbox_drivers)
# bench: the simulator library (the rig, the nodes and plants; it brings the
# daemon's cycle, the drivers and the firmware).
set(cutbox_fuzz_libs_bench cutbox_sim)

foreach(t ${cutbox_fuzz_targets})
  add_executable(fuzz_${t}_regress fuzz_${t}.cc regress_main.cc)
  target_include_directories(fuzz_${t}_regress PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests/unit)
  target_link_libraries(fuzz_${t}_regress PRIVATE ${cutbox_fuzz_libs_${t}} cutbox_warnings)
  add_test(NAME fuzz_${t}_corpus
           COMMAND fuzz_${t}_regress ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
  set_tests_properties(fuzz_${t}_corpus PROPERTIES LABELS unit TIMEOUT 120)
endforeach()

if(CUTBOX_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "CUTBOX_FUZZ=ON needs clang (libFuzzer); the compiler is ${CMAKE_CXX_COMPILER_ID}")
  endif()
  if(NOT CMAKE_CXX_FLAGS MATCHES "fuzzer-no-link")
    message(WARNING "CUTBOX_FUZZ: CMAKE_CXX_FLAGS lacks -fsanitize=fuzzer-no-link: the firmware is not "
                    "instrumented, the fuzzer gets no coverage from it (use host_tools/fuzz/run-fuzz)")
  endif()
  # The store reader alone (drivers/param_store.cc) and the simulated flash, not
  # all of cutbox_drivers and cutbox_sim: the fuzz build needs nothing of SocketCAN.
  set(cutbox_fuzz_libs_param_image cutbox_firmware)
  set(cutbox_fuzz_srcs_param_image ${PROJECT_SOURCE_DIR}/drivers/param_store.cc
                                   ${PROJECT_SOURCE_DIR}/drivers/file_bytes.cc ${PROJECT_SOURCE_DIR}/drivers/os_error.cc
                                   ${PROJECT_SOURCE_DIR}/host_tools/sim/mem_block_device.cc)
  # The box: the key store and Nettle's CMAC only.
  set(cutbox_fuzz_libs_box cutbox_firmware PkgConfig::NETTLE)
  set(cutbox_fuzz_srcs_box ${PROJECT_SOURCE_DIR}/drivers/key_store.cc ${PROJECT_SOURCE_DIR}/drivers/mac_nettle.cc)
  foreach(t ${cutbox_fuzz_targets})
    add_executable(fuzz_${t} fuzz_${t}.cc ${cutbox_fuzz_srcs_${t}})
    target_include_directories(fuzz_${t} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/drivers
                               ${PROJECT_SOURCE_DIR}/host_tools ${PROJECT_SOURCE_DIR}/tests/unit)
    target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(fuzz_${t} PRIVATE ${cutbox_fuzz_libs_${t}} cutbox_warnings)
  endforeach()
endif()
