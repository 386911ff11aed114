# The command-line tools. Every one follows rtos_shim/command_line.h (CLI11:
# --help, --version, usage errors exit 2) and writes JSON with nlohmann-json.
function(cutbox_tool name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE cutbox_cli nlohmann_json::nlohmann_json cutbox_warnings)
endfunction()

# Worst-case bus load of the frame set (cutbox-busload, the fault matrix).
add_library(cutbox_bus_load STATIC bus_load.cc)
target_include_directories(cutbox_bus_load PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_link_libraries(cutbox_bus_load PUBLIC cutbox_firmware PRIVATE cutbox_warnings)

# What the bus tools share: the parameter source they run on, the protocol's
# value names, the simulators' scene, the node watchdog rule (tool_support.h).
# --params / --image / --store, loaded and validated one way for every tool.
add_library(cutbox_params_choice STATIC params_choice.cc)
target_include_directories(cutbox_params_choice PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_link_libraries(cutbox_params_choice PUBLIC cutbox_params_host cutbox_drivers cutbox_firmware
                      PRIVATE cutbox_cli cutbox_warnings)

add_library(cutbox_bus_tools STATIC tool_support.cc)
target_include_directories(cutbox_bus_tools PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_link_libraries(cutbox_bus_tools PUBLIC cutbox_sim cutbox_params_choice cutbox_params_host cutbox_drivers cutbox_rtos_shim
                      PRIVATE cutbox_cli cutbox_warnings)

# The laws on CSV, the closed-loop demo, the image and key tools, the protocol tools.
cutbox_tool(cutbox-law cutbox_law.cc law_csv.cc)
target_link_libraries(cutbox-law PRIVATE cutbox_firmware cutbox_params_choice)
cutbox_tool(cutbox-demo cutbox_demo.cc)
target_link_libraries(cutbox-demo PRIVATE cutbox_sim cutbox_params_host cutbox_drivers)
cutbox_tool(cutbox-param cutbox_param.cc param_files.cc param_commands.cc)
target_link_libraries(cutbox-param PRIVATE cutbox_params_host cutbox_drivers cutbox_firmware)
cutbox_tool(cutbox-keys cutbox_keys.cc keys_files.cc keys_commands.cc)
target_link_libraries(cutbox-keys PRIVATE cutbox_drivers)
cutbox_tool(cutbox-dbc cutbox_dbc.cc dbc_text.cc)
target_link_libraries(cutbox-dbc PRIVATE cutbox_firmware)
cutbox_tool(cutbox-frames cutbox_frames.cc frames_typed.cc)
target_link_libraries(cutbox-frames PRIVATE cutbox_firmware)
cutbox_tool(cutbox-busload cutbox_busload.cc)
target_link_libraries(cutbox-busload PRIVATE cutbox_bus_load cutbox_params_choice)

# The bus tools on SocketCAN: device simulators, operator console, recorder
# (the conformance of a device node: ../conformance).
cutbox_tool(cutbox-sim cutbox_sim.cc sim_node_loop.cc)
target_link_libraries(cutbox-sim PRIVATE cutbox_bus_tools)
cutbox_tool(cutbox-console cutbox_console.cc console_requests.cc console_status.cc)
target_link_libraries(cutbox-console PRIVATE cutbox_bus_tools)
cutbox_tool(cutbox-record cutbox_record.cc record_iface.cc)
target_link_libraries(cutbox-record PRIVATE cutbox_bus_tools)

# Hours of simulated operation through Box::step() with both device nodes; counts
# its allocations after start-up (support/alloc_counter.h) unless sanitized.
cutbox_tool(cutbox-soak cutbox_soak.cc soak_rig.cc soak_checks.cc)
target_link_libraries(cutbox-soak PRIVATE cutbox_sim)
if(NOT CUTBOX_SANITIZE)
  target_link_libraries(cutbox-soak PRIVATE cutbox_alloc_counter)
  target_compile_definitions(cutbox-soak PRIVATE CUTBOX_SOAK_COUNT_ALLOCS EIGEN_RUNTIME_NO_MALLOC)
endif()

# The simulated experiment: one trial in process, and the replay of its log.
cutbox_tool(cutbox-trial cutbox_trial.cc trial_files.cc)
target_link_libraries(cutbox-trial PRIVATE cutbox_study cutbox_bus_tools)
cutbox_tool(cutbox-replay cutbox_replay.cc)
target_link_libraries(cutbox-replay PRIVATE cutbox_study cutbox_bus_tools)
