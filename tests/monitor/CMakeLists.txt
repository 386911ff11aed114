# cutbox-monitor (docs/monitor.md), without a bus: Python unittest on logs that
# cutbox-trial makes in simulated time. monitor_page drives Debian's headless
# Chromium (tests/monitor/cdp.py); the vcan session is vcan_monitor (tests/CMakeLists.txt).
add_test(NAME monitor_py
         COMMAND ${CUTBOX_PYTHON} -m unittest -v test_monitor
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(monitor_py PROPERTIES LABELS tools TIMEOUT 300
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
add_test(NAME monitor_page
         COMMAND ${CUTBOX_PYTHON} -m unittest -v test_page
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(monitor_page PROPERTIES LABELS tools TIMEOUT 300 RUN_SERIAL TRUE
                     ENVIRONMENT "CUTBOX_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
