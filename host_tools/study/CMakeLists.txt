# The simulated experiment: model constants (config/models.toml), the candump
# writer and the in-process trial on the one rig (sim/bench.h). The study shapes
# and the operator are plants (cutbox_plant); the tools cutbox-trial and
# cutbox-replay are built with the other tools (tools/CMakeLists.txt).
add_library(cutbox_study STATIC
  model_config.cc
  candump.cc
  trial_runner.cc)
target_include_directories(cutbox_study PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_include_directories(cutbox_study SYSTEM PRIVATE ${TOMLPLUSPLUS_INCLUDE_DIR})
target_compile_definitions(cutbox_study PRIVATE TOML_HEADER_ONLY=1)
target_link_libraries(cutbox_study PUBLIC cutbox_sim cutbox_plant cutbox_firmware
                      PRIVATE cutbox_cli cutbox_warnings)
