# --- the simulated experiment (issue 5): model constants (config/models.toml),
# study shapes and operator, the in-process trial, cutbox-trial and cutbox-replay.
add_library(cutbox_study STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/../plant/study_shapes.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/../plant/study_operator.cc
  model_config.cc
  candump.cc
  trial_runner.cc)
target_include_directories(cutbox_study PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_include_directories(cutbox_study SYSTEM PRIVATE ${TOMLPLUSPLUS_INCLUDE_DIR})
target_compile_definitions(cutbox_study PRIVATE TOML_HEADER_ONLY=1 CUTBOX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(cutbox_study PUBLIC cutbox_bus_tools cutbox_sim cutbox_plant cutbox_firmware
                      PRIVATE cutbox_warnings)

add_executable(cutbox-trial ../tools/cutbox_trial.cc)
target_compile_definitions(cutbox-trial PRIVATE CUTBOX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(cutbox-trial PRIVATE cutbox_study cutbox_warnings)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/../tools/cutbox_replay.cc)
  add_executable(cutbox-replay ../tools/cutbox_replay.cc)
  target_link_libraries(cutbox-replay PRIVATE cutbox_study cutbox_warnings)
endif()
