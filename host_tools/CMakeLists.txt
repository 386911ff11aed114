# host_tools: everything that runs beside the box, never inside it. Each folder
# builds itself (its own CMakeLists.txt) and links only the folders added before
# it, plus firmware, drivers and rtos_shim. Sources include each other as
# "folder/file.h" from this directory.
set(CUTBOX_HOST_TOOLS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
find_path(TOMLPLUSPLUS_INCLUDE_DIR toml++/toml.h REQUIRED)

add_subdirectory(support)  # the allocation counter (soak, allocation tests)
add_subdirectory(params)   # parameter text and TOML sources: cutbox_params_host
add_subdirectory(plant)    # plants and scripted operators: cutbox_plant
add_subdirectory(sim)      # device nodes, closed loop, the simulated-time rig: cutbox_sim
add_subdirectory(study)    # model constants, candump writer, the in-process trial: cutbox_study
add_subdirectory(tools)    # the command-line tools, the images under <build>/config
add_subdirectory(faults)   # the fault-injection matrix in simulated time: cutbox-faults
add_subdirectory(conformance)  # cutbox-conformance: a device node against docs/device_contract.md
add_subdirectory(analysis)     # the compiled closest-point search of the trial metrics (Python loads it)
