# host_tools: everything that runs beside the box, never inside it: parameter
# text and sources, plant models, the closed-loop simulator, CLI tools.
find_package(PkgConfig QUIET)
find_path(TOMLPLUSPLUS_INCLUDE_DIR toml++/toml.h REQUIRED)

# Parameter text (error messages) and TOML parameter sources.
add_library(cutbox_params_host STATIC
  params/param_text.cc
  params/param_source.cc)
target_include_directories(cutbox_params_host PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(cutbox_params_host SYSTEM PRIVATE ${TOMLPLUSPLUS_INCLUDE_DIR})
target_compile_definitions(cutbox_params_host PRIVATE TOML_HEADER_ONLY=1)
target_link_libraries(cutbox_params_host PUBLIC cutbox_firmware PRIVATE cutbox_warnings)

# Plant models: master, slave, clay, scripted operator (shared by the closed-loop
# tests, the device simulators, the trial runner and the soak).
add_library(cutbox_plant STATIC
  plant/master_device.cc
  plant/slave_robot.cc
  plant/clay.cc
  plant/scripted_operator.cc)
target_include_directories(cutbox_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_plant PUBLIC cutbox_firmware PRIVATE cutbox_warnings)

# Closed loop in simulated time: Core + plants + operator.
add_library(cutbox_sim STATIC
  sim/closed_loop.cc
  sim/node_contract.cc)
target_include_directories(cutbox_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_sim PUBLIC cutbox_firmware cutbox_plant PRIVATE cutbox_warnings)

add_executable(cutbox-law tools/cutbox_law.cc)
target_link_libraries(cutbox-law PRIVATE cutbox_firmware cutbox_params_host cutbox_warnings)

add_executable(cutbox-demo tools/cutbox_demo.cc)
target_link_libraries(cutbox-demo PRIVATE cutbox_sim cutbox_params_host cutbox_warnings)
target_link_libraries(cutbox-demo PRIVATE cutbox_drivers)  # --- parameter image (issue 4): --store

# --- parameter image (issue 4): the image tool, and the images the build produces
# from config/ (default.cbp from params.toml, the emulator profile and the expert
# example) under <build>/config/. docs/param_image.md.
add_executable(cutbox-param tools/cutbox_param.cc)
target_link_libraries(cutbox-param PRIVATE cutbox_params_host cutbox_drivers cutbox_firmware cutbox_warnings)

# --- authenticated frames (issue 12): the link key store tool.
add_executable(cutbox-keys tools/cutbox_keys.cc)
target_link_libraries(cutbox-keys PRIVATE cutbox_drivers cutbox_warnings)

set(CUTBOX_IMAGE_DIR ${CMAKE_BINARY_DIR}/config)
set(cutbox_image_files)
foreach(entry "default=config/params.toml" "emulator=config/profiles/emulator.toml"
              "expert=config/profiles/expert.toml")
  string(REPLACE "=" ";" entry_parts "${entry}")
  list(GET entry_parts 0 image_name)
  list(GET entry_parts 1 image_source)
  set(image_file ${CUTBOX_IMAGE_DIR}/${image_name}.cbp)
  add_custom_command(
    OUTPUT ${image_file}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CUTBOX_IMAGE_DIR}
    COMMAND cutbox-param compile ${PROJECT_SOURCE_DIR}/${image_source} -o ${image_file}
    DEPENDS cutbox-param ${PROJECT_SOURCE_DIR}/${image_source}
    COMMENT "Compiling the parameter image ${image_name}.cbp from ${image_source}"
    VERBATIM)
  list(APPEND cutbox_image_files ${image_file})
endforeach()
add_custom_target(cutbox_images ALL DEPENDS ${cutbox_image_files})

# --- protocol tools and device nodes (issue 3)
# DBC from the protocol table, firmware-encoded sample frames for the
# independent DBC decode test, and the worst-case bus load of the frame set.
add_library(cutbox_bus_load STATIC tools/bus_load.cc)
target_include_directories(cutbox_bus_load PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_bus_load PUBLIC cutbox_firmware PRIVATE cutbox_warnings)

add_executable(cutbox-dbc tools/cutbox_dbc.cc)
target_link_libraries(cutbox-dbc PRIVATE cutbox_firmware cutbox_warnings)

add_executable(cutbox-frames tools/cutbox_frames.cc)
target_link_libraries(cutbox-frames PRIVATE cutbox_firmware cutbox_warnings)

add_executable(cutbox-busload tools/cutbox_busload.cc)
target_link_libraries(cutbox-busload PRIVATE cutbox_bus_load cutbox_params_host cutbox_warnings)

# Device nodes (master, slave) as pure logic, in the simulator library.
target_sources(cutbox_sim PRIVATE sim/device_node.cc)
target_link_libraries(cutbox_sim PUBLIC cutbox_drivers)  # the nodes' link keys and MAC (issue 12)
# The one simulated-time rig (box, both nodes, loopback ports, the daemon's cycle).
target_sources(cutbox_sim PRIVATE sim/bench.cc)
target_link_libraries(cutbox_sim PUBLIC cutbox_rtos_shim)

# --- CLI tools and vcan tests (issue 3): the device simulators, the operator
# console, the recorder and the conformance tool on SocketCAN; they share the
# parameter loading, value names and scene of tools/tool_support.cc.
target_sources(cutbox_plant PRIVATE plant/shape_operator.cc)
add_library(cutbox_bus_tools STATIC tools/tool_support.cc)
target_include_directories(cutbox_bus_tools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cutbox_bus_tools PUBLIC cutbox_sim cutbox_params_host cutbox_drivers cutbox_rtos_shim
                      PRIVATE cutbox_warnings)
foreach(tool sim console record conformance)
  add_executable(cutbox-${tool} tools/cutbox_${tool}.cc)
  target_link_libraries(cutbox-${tool} PRIVATE cutbox_bus_tools cutbox_warnings)
endforeach()

# --- proof (issue 6): the fault-injection matrix in simulated time (Box + device
# nodes + loopback ports); writes docs/fault_matrix.md with --markdown.
add_executable(cutbox-faults tools/cutbox_faultmatrix.cc)
target_link_libraries(cutbox-faults PRIVATE cutbox_bus_tools cutbox_sim cutbox_rtos_shim cutbox_drivers cutbox_bus_load cutbox_warnings)
target_compile_definitions(cutbox-faults PRIVATE CUTBOX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# --- fuzzing and soak (issue 6): cutbox-soak, hours of simulated operation
# through Box::step() with both device nodes; counts allocations after start-up
# (its own malloc/new, as tests/unit/alloc_test.cc; not with the sanitizers,
# which replace the allocator themselves).
add_executable(cutbox-soak tools/cutbox_soak.cc)
target_link_libraries(cutbox-soak PRIVATE cutbox_sim cutbox_warnings)
if(NOT CUTBOX_SANITIZE)
  # The process-wide allocation counter (support/alloc_counter.h), shared with
  # tests/unit/alloc_test.cc and loop_alloc_test.cc; an OBJECT library, so its
  # malloc/new always replace the C library's.
  add_library(cutbox_alloc_counter OBJECT support/alloc_counter.cc)
  target_include_directories(cutbox_alloc_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(cutbox_alloc_counter PRIVATE cutbox_warnings)
  target_link_libraries(cutbox-soak PRIVATE cutbox_alloc_counter)
  target_compile_definitions(cutbox-soak PRIVATE CUTBOX_SOAK_COUNT_ALLOCS EIGEN_RUNTIME_NO_MALLOC)
endif()

# --- the simulated experiment (issue 5): the study library (study/CMakeLists.txt),
# cutbox-trial and cutbox-replay.
target_sources(cutbox_plant PRIVATE plant/study_shapes.cc plant/study_operator.cc)
add_subdirectory(study)
add_executable(cutbox-trial tools/cutbox_trial.cc)
target_compile_definitions(cutbox-trial PRIVATE CUTBOX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(cutbox-trial PRIVATE cutbox_study cutbox_bus_tools cutbox_warnings)
add_executable(cutbox-replay tools/cutbox_replay.cc)
target_link_libraries(cutbox-replay PRIVATE cutbox_study cutbox_bus_tools cutbox_warnings)
