# Tests mirror the tree. ctest labels: unit (fast), sim (closed loop), tools (CLI).
find_package(GTest REQUIRED)
include(GoogleTest)

function(cutbox_gtest name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest GTest::gtest_main cutbox_warnings)
  # Any dynamic Eigen allocation in code under test aborts the test.
  target_compile_definitions(${name} PRIVATE EIGEN_RUNTIME_NO_MALLOC
                             CUTBOX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

cutbox_gtest(law_test unit unit/law_test.cc)
target_link_libraries(law_test PRIVATE cutbox_firmware)

cutbox_gtest(law_property_test unit unit/law_property_test.cc)
target_link_libraries(law_property_test PRIVATE cutbox_firmware)
cutbox_gtest(law_scale_test unit unit/law_scale_test.cc)
target_link_libraries(law_scale_test PRIVATE cutbox_firmware)
cutbox_gtest(law_clutch_test unit unit/law_clutch_test.cc)
target_link_libraries(law_clutch_test PRIVATE cutbox_firmware)

cutbox_gtest(limits_test unit unit/limits_test.cc)
target_link_libraries(limits_test PRIVATE cutbox_firmware)

cutbox_gtest(supervisor_test unit unit/supervisor_test.cc)
target_link_libraries(supervisor_test PRIVATE cutbox_firmware)
cutbox_gtest(supervisor_clutch_test unit unit/supervisor_clutch_test.cc)
target_link_libraries(supervisor_clutch_test PRIVATE cutbox_firmware)
cutbox_gtest(supervisor_tare_test unit unit/supervisor_tare_test.cc)
target_link_libraries(supervisor_tare_test PRIVATE cutbox_firmware)
cutbox_gtest(profiles_test unit unit/profiles_test.cc)
target_link_libraries(profiles_test PRIVATE cutbox_firmware cutbox_params_host)

cutbox_gtest(params_test unit unit/params_test.cc)
target_link_libraries(params_test PRIVATE cutbox_firmware cutbox_params_host)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/unit/param_source_test.cc)
cutbox_gtest(param_source_test unit unit/param_source_test.cc)
target_link_libraries(param_source_test PRIVATE cutbox_params_host)
endif()

cutbox_gtest(command_line_test unit unit/command_line_test.cc)
target_link_libraries(command_line_test PRIVATE cutbox_cli)

cutbox_gtest(plant_test unit unit/plant_test.cc)
target_link_libraries(plant_test PRIVATE cutbox_plant)

cutbox_gtest(closed_loop_test sim sim/closed_loop_test.cc)
target_link_libraries(closed_loop_test PRIVATE cutbox_sim)

# Allocation counting replaces the global allocator; sanitizers replace it too,
# so this test only exists in non-sanitized builds.
if(NOT CUTBOX_SANITIZE)
  cutbox_gtest(alloc_test unit unit/alloc_test.cc)
  target_link_libraries(alloc_test PRIVATE cutbox_firmware cutbox_alloc_counter)
endif()

add_test(NAME gen_params_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v test_gen_params
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/unit)
set_tests_properties(gen_params_py PROPERTIES LABELS unit
                     ENVIRONMENT "CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR};CUTBOX_BUILD_DIR=${CMAKE_BINARY_DIR}")

add_test(NAME cutbox_law_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v cutbox_law_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(cutbox_law_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

add_test(NAME demo_runs COMMAND cutbox-demo --quick)
set_tests_properties(demo_runs PROPERTIES LABELS sim)

if(CUTBOX_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# The parameter image: codec, A/B store with the power-cut proof, boot from the
# store, and the cutbox-param tool. docs/param_image.md.
cutbox_gtest(param_image_test unit unit/param_image_test.cc)
target_link_libraries(param_image_test PRIVATE cutbox_firmware)

cutbox_gtest(param_store_test unit unit/param_store_test.cc)
target_link_libraries(param_store_test PRIVATE cutbox_drivers cutbox_sim)

cutbox_gtest(param_boot_test unit unit/param_boot_test.cc)
target_link_libraries(param_boot_test PRIVATE cutbox_drivers cutbox_params_host)

# The safety envelope of a cell image: docs/envelope.md.
cutbox_gtest(auth_test unit unit/auth_test.cc)
target_link_libraries(auth_test PRIVATE cutbox_firmware cutbox_drivers)

cutbox_gtest(envelope_test unit unit/envelope_test.cc)
target_link_libraries(envelope_test PRIVATE cutbox_firmware cutbox_drivers cutbox_params_host)

add_test(NAME cutbox_param_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v cutbox_param_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(cutbox_param_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR};CUTBOX_IMAGE_DIR=${CMAKE_BINARY_DIR}/config")

# Authenticated frames (docs/authentication.md): the link key store tool.
# From the build tree: a command the tool accepts by mistake writes its keys
# there, never into the sources.
add_test(NAME cutbox_keys_py
         COMMAND ${CUTBOX_PYTHON} -m unittest discover -v -s ${CMAKE_CURRENT_SOURCE_DIR}/tools -p cutbox_keys_test.py
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(cutbox_keys_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

# Authenticated frames, the bus tools' side: tools::StatusAuth
# (the console's and recorder's BOX_STATUS check) on a keyed Box, and the Python
# MAC of tests/vcan/v2frames.py against frames the C++ side sealed (no CAN).
cutbox_gtest(status_auth_test tools tools/status_auth_test.cc)
target_link_libraries(status_auth_test PRIVATE cutbox_bus_tools)
# cutbox-console status --follow: which BOX_STATUS changes make a line, and the
# follow loop on a keyed Box's frames through a fake port in simulated time (no CAN).
cutbox_gtest(console_follow_test unit tools/console_follow_test.cc
             ${PROJECT_SOURCE_DIR}/host_tools/tools/console_status.cc)
target_link_libraries(console_follow_test PRIVATE cutbox_bus_tools nlohmann_json::nlohmann_json)
add_executable(seal_vectors tools/seal_vectors.cc)
target_link_libraries(seal_vectors PRIVATE cutbox_drivers cutbox_firmware cutbox_warnings)
add_test(NAME v2frames_mac_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v v2frames_mac_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(v2frames_mac_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

# The bus tools' command lines (usage errors, exit codes, the console's v2
# flags) without a CAN interface.
add_test(NAME bus_tools_cli_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v bus_tools_cli_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(bus_tools_cli_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

# cutbox-conformance's command line (--help, --version, usage errors) without a CAN interface.
add_test(NAME conformance_cli_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v conformance_cli_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(conformance_cli_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

# The Python and bash tools' command lines: --help, usage errors, --opt=value,
# --version with the build's parameter schema; no bus.
add_test(NAME python_cli_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v python_cli_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(python_cli_py PROPERTIES LABELS tools TIMEOUT 300
                     ENVIRONMENT "CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR};CUTBOX_BUILD_DIR=${CMAKE_BINARY_DIR}")

# The vcan harness (docs/vcan.md): real SocketCAN through host_tools/with-vcan
# (native vcan where the kernel has it, user-mode-linux otherwise). ASan cannot
# run under user-mode-linux, so host_tools/check runs this label from the
# release preset only, and says so.
add_test(NAME vcan_harness
         COMMAND ${PROJECT_SOURCE_DIR}/host_tools/with-vcan -- ${PROJECT_SOURCE_DIR}/tests/vcan/harness_test.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME vcan_exit_codes
         COMMAND ${PROJECT_SOURCE_DIR}/tests/vcan/exit_code_test.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(vcan_harness vcan_exit_codes PROPERTIES LABELS vcan TIMEOUT 900)

# Protocol tools and device nodes: the protocol table and codec,
# Box fed bad frames, the bus load count, the DBC (committed = generated, and
# decoded by python3-canmatrix), and Box + device nodes on an in-memory bus.
cutbox_gtest(protocol_test unit unit/protocol_test.cc)
target_link_libraries(protocol_test PRIVATE cutbox_firmware cutbox_drivers)  # drivers: the TEST keys
cutbox_gtest(typed_codec_test unit unit/typed_codec_test.cc)
target_link_libraries(typed_codec_test PRIVATE cutbox_firmware)
# The box's side of authentication, one test per attack.
cutbox_gtest(box_auth_test unit unit/box_auth_test.cc)
target_link_libraries(box_auth_test PRIVATE cutbox_firmware cutbox_drivers)

cutbox_gtest(bus_load_test unit tools/bus_load_test.cc)
target_link_libraries(bus_load_test PRIVATE cutbox_bus_load cutbox_params_host)

cutbox_gtest(box_bus_test sim sim/box_bus_test.cc)
target_link_libraries(box_bus_test PRIVATE cutbox_sim)
cutbox_gtest(device_node_test sim sim/device_node_test.cc)
target_link_libraries(device_node_test PRIVATE cutbox_sim)

add_test(NAME dbc_up_to_date
         COMMAND cutbox-dbc --check ${PROJECT_SOURCE_DIR}/config/cutbox.dbc)
set_tests_properties(dbc_up_to_date PROPERTIES LABELS tools)

add_test(NAME dbc_canmatrix_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v dbc_canmatrix_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(dbc_canmatrix_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

add_test(NAME busload_default_within_budget COMMAND cutbox-busload --params ${PROJECT_SOURCE_DIR}/config/params.toml)
add_test(NAME busload_shared_within_budget COMMAND cutbox-busload --shared --trace)
# 1 Mbit/s data phase: the separate buses are over 30 %; the tool must exit exactly 1.
add_test(NAME busload_over_budget_exits_1
         COMMAND sh -c "\"$0\" --data-bps 1000000; test $? -eq 1" $<TARGET_FILE:cutbox-busload>)
set_tests_properties(busload_default_within_budget busload_shared_within_budget busload_over_budget_exits_1
                     PROPERTIES LABELS tools)

# The loop in simulated time, the SocketCAN port's pure parts, the daemon's
# command line.
cutbox_gtest(loop_test unit unit/loop_test.cc)
target_link_libraries(loop_test PRIVATE cutbox_rtos_shim)
# --emulator only on virtual CAN links (the link-kind decision and parser).
cutbox_gtest(link_kind_test unit unit/link_kind_test.cc)
target_link_libraries(link_kind_test PRIVATE cutbox_rtos_shim)
cutbox_gtest(socketcan_port_test unit unit/socketcan_port_test.cc)
target_link_libraries(socketcan_port_test PRIVATE cutbox_drivers)
if(NOT CUTBOX_SANITIZE)
  cutbox_gtest(loop_alloc_test unit unit/loop_alloc_test.cc)
  target_link_libraries(loop_alloc_test PRIVATE cutbox_rtos_shim cutbox_alloc_counter)
endif()
# The daemon's command line and life cycle (--null-port).
add_test(NAME cutbox_daemon_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v cutbox_daemon_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(cutbox_daemon_py PROPERTIES LABELS tools
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
# The daemon on real SocketCAN through the harness
# (python-can as the peer; the emulator profile under user-mode-linux).
add_test(NAME vcan_daemon_socketcan
         COMMAND ${PROJECT_SOURCE_DIR}/host_tools/with-vcan -- ${CUTBOX_PYTHON}
                 ${PROJECT_SOURCE_DIR}/tests/vcan/daemon_socketcan_test.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(vcan_daemon_socketcan PROPERTIES LABELS vcan TIMEOUT 900)

# Analysis (docs/analysis.md): metrics, statistics, report (Python, Debian packages)
add_test(NAME analysis_py
         COMMAND ${CUTBOX_PYTHON} -m unittest discover -s tests/analysis -v
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(analysis_py PROPERTIES LABELS tools TIMEOUT 300)
if(TARGET cutbox_closest)
  # The compiled closest-point search of this build, required (not the numpy fallback).
  set_tests_properties(analysis_py PROPERTIES ENVIRONMENT "CUTBOX_LIB_DIR=${CMAKE_BINARY_DIR}/lib;CUTBOX_NATIVE=1")
endif()

# CLI tools and vcan tests: the simulators' scene (shape operator,
# device nodes, box) in simulated time; the tools on real SocketCAN through the
# harness (one user-mode-linux boot per script).
cutbox_gtest(shape_cut_test sim sim/shape_cut_test.cc)
target_link_libraries(shape_cut_test PRIVATE cutbox_bus_tools)
foreach(t bus_engage bus_watchdog bus_badframes bus_conformance bus_requests bus_replay)
  add_test(NAME vcan_${t}
           COMMAND ${PROJECT_SOURCE_DIR}/host_tools/with-vcan -- ${PROJECT_SOURCE_DIR}/tests/vcan/${t}_test.sh
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  # RUN_SERIAL: they judge rates and node timing on an emulated CPU; a second
  # guest or a compile beside them on the 2-core machine is what makes them slow.
  set_tests_properties(vcan_${t} PROPERTIES LABELS vcan TIMEOUT 900 RUN_SERIAL TRUE
                       ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_BUILD_DIR=${CMAKE_BINARY_DIR}")
endforeach()

# The monitor (docs/monitor.md): its decoder, model, metrics, sources and web
# API without a bus, its page in headless Chromium on a followed log; and in a
# vcan session the page through a live session (IDLE -> ACTIVE U -> FAULT), the
# monitor live on SocketCAN with requests.
add_subdirectory(monitor)
add_test(NAME vcan_monitor COMMAND ${CUTBOX_PYTHON} ${PROJECT_SOURCE_DIR}/tests/vcan/monitor_test.py
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(vcan_monitor PROPERTIES LABELS vcan TIMEOUT 900 RUN_SERIAL TRUE
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_BUILD_DIR=${CMAKE_BINARY_DIR}")

# The install and the package (issue 16): staged into a scratch root, the tools
# run from there, the unit verified, the example gateway built against the
# installed CMake package, cutbox-doctor's JSON, the .deb through lintian; and on
# the bus: the main job through the installed binaries and the example gateway
# under the installed cutbox-conformance. Not in a sanitizer build (the example
# would link instrumented libraries without the runtime).
if(NOT CUTBOX_SANITIZE AND NOT CUTBOX_UBSAN_ONLY)
  add_test(NAME package_py COMMAND ${CUTBOX_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/package/package_test.py)
  set_tests_properties(package_py PROPERTIES LABELS package TIMEOUT 600 RESOURCE_LOCK package_stage
                       ENVIRONMENT "CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR};CUTBOX_BUILD_DIR=${CMAKE_BINARY_DIR}")
  add_test(NAME vcan_installed COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/vcan/installed_test.sh ${CMAKE_BINARY_DIR}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(vcan_installed PROPERTIES LABELS vcan TIMEOUT 900 RUN_SERIAL TRUE RESOURCE_LOCK package_stage)
endif()

# Fuzzing and soak: the fuzz targets' seed corpora through their
# regression runners (label unit; libFuzzer binaries with clang and
# CUTBOX_FUZZ=ON, host_tools/fuzz/run-fuzz), and a short simulated soak.
add_subdirectory(fuzz)
# 5 simulated minutes (about 8 s; 3 under the sanitizers): every mode, one
# injected slave silence and its reset. The 24 h run: cutbox-soak --hours 24.
if(CUTBOX_SANITIZE)
  set(cutbox_soak_minutes 3)
else()
  set(cutbox_soak_minutes 5)
endif()
add_test(NAME soak_short COMMAND cutbox-soak --minutes ${cutbox_soak_minutes} --seed 1 --quiet)
set_tests_properties(soak_short PROPERTIES LABELS sim TIMEOUT 300)

# The fault-injection matrix in simulated time (docs/fault_matrix.md; every row
# must pass), and the check that its proofs catch planted violations.
add_test(NAME fault_matrix COMMAND cutbox-faults)
add_test(NAME fault_matrix_self_check COMMAND cutbox-faults --self-check)
set_tests_properties(fault_matrix fault_matrix_self_check PROPERTIES LABELS sim TIMEOUT 900)
# 84 rows: about 3 s in the release preset; under ASan+UBSan at -O0 some 60x slower.
# docs/hazard_log.md cites the rows by number and name: they must match.
add_test(NAME hazard_log_refs_py
         COMMAND ${CUTBOX_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/hazard_log_refs_test.py
                 $<TARGET_FILE:cutbox-faults> ${PROJECT_SOURCE_DIR}/docs/hazard_log.md)
set_tests_properties(hazard_log_refs_py PROPERTIES LABELS tools TIMEOUT 60)
# Its command line (--help, --version, usage errors, --opt=value) and the reports of one row.
add_test(NAME fault_matrix_cli_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v faults_cli_test
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
set_tests_properties(fault_matrix_cli_py PROPERTIES LABELS tools TIMEOUT 120
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

# The simulated experiment (docs/trial.md): models, shapes, operator, trials; the CLI and replay
if(TARGET cutbox_study)
  cutbox_gtest(study_trial_test sim sim/study_trial_test.cc)
  target_link_libraries(study_trial_test PRIVATE cutbox_study)
  cutbox_gtest(trial_text_test sim sim/trial_text_test.cc)
  target_link_libraries(trial_text_test PRIVATE cutbox_study)
  add_test(NAME cutbox_trial_py
           COMMAND ${CUTBOX_PYTHON} -m unittest -v cutbox_trial_test
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools)
  set_tests_properties(cutbox_trial_py PROPERTIES LABELS sim
                       ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY};CUTBOX_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()

# The simulated study (docs/study.md): cutbox-study on a stand-in
# trial binary (study/fake_trial.py), and a 5-subject study with the real cutbox-trial.
# Python only (the trial binary has its own tests): not in sanitized builds, where
# a sanitized cutbox-trial would make the 45-trial study several times slower.
if(NOT CUTBOX_SANITIZE)
add_test(NAME study_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v test_study
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/study)
set_tests_properties(study_py PROPERTIES LABELS tools TIMEOUT 300)
endif()
if(TARGET cutbox-trial AND NOT CUTBOX_SANITIZE)
  add_test(NAME study_e2e_py
           COMMAND ${CUTBOX_PYTHON} -m unittest -v test_study_e2e
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/study)
  set_tests_properties(study_e2e_py PROPERTIES LABELS tools TIMEOUT 600
                       ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
endif()

# Benchmarks (docs/benchmarks.md): `cmake --build <dir> --target bench` builds what the
# benchmarks need and runs host_tools/bench/bench-all on this build (minutes;
# never part of ctest).
if(CUTBOX_BUILD_BENCH)
  add_custom_target(bench
    COMMAND ${PROJECT_SOURCE_DIR}/host_tools/bench/bench-all --no-build ${CMAKE_BINARY_DIR}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    USES_TERMINAL
    COMMENT "host_tools/bench/bench-all ${CMAKE_BINARY_DIR}")
  add_dependencies(bench core_bench core_step_count cutbox cutbox-busload cutbox-demo)
  if(TARGET cutbox-trial)
    add_dependencies(bench cutbox-trial)
  endif()
endif()
