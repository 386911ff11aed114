# Plant models (master, slave, clay) and the scripted operators (the simulators'
# shape operator, the study's shapes and operator), shared by the closed-loop
# tests, the device simulators, the trial runner and the soak.
add_library(cutbox_plant STATIC
  master_device.cc
  slave_robot.cc
  clay.cc
  scripted_operator.cc
  shape_operator.cc
  study_shapes.cc
  study_operator.cc)
target_include_directories(cutbox_plant PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_link_libraries(cutbox_plant PUBLIC cutbox_firmware PRIVATE cutbox_warnings)
