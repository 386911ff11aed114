# config: the data the box and its tools run on, in the build tree and in an
# install (the same layout in both, rtos_shim/data_dir.h):
#   <prefix>/bin/                 the daemon and the tools
#   <prefix>/share/cutbox/config/ params.toml, models.toml, cutbox.dbc, profiles/,
#                                 examples/, the compiled images (*.cbp)
#   <prefix>/share/cutbox/host_tools/  the Python tools the C++ tools run
#                                 (analysis, support, params, doctor, monitor)
# plus, installed only: the systemd unit and the CAN FD .network files, docs
# under share/doc/cutbox, /etc/cutbox (the link keys, root-only) and
# /var/lib/cutbox (the parameter store).

# The build tree: <build>/share/cutbox links each entry to the source tree (and
# the images to <build>/config), so a tool run from <build>/bin finds what an
# installed one finds under <prefix>/share/cutbox. Entries added to config/ need
# a re-configure (the links are made here).
set(cutbox_build_data ${CMAKE_BINARY_DIR}/share/cutbox)
file(MAKE_DIRECTORY ${cutbox_build_data}/config)
foreach(entry cutbox.dbc params.toml models.toml test.keys profiles examples)
  file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR}/${entry} ${cutbox_build_data}/config/${entry} SYMBOLIC)
endforeach()
# The images the build produces from config/ under <build>/config: default.cbp
# from params.toml, the emulator profile and the soft-walls example (docs/param_image.md);
# each with the constraint profiles its source names (profiles/novice.toml, expert.toml).
# One list: compiled here, linked into <build>/share/cutbox/config, installed below.
set(CUTBOX_IMAGE_DIR ${CMAKE_BINARY_DIR}/config)
set(cutbox_image_files)
foreach(entry "default=params.toml" "emulator=profiles/emulator.toml" "soft_walls=examples/soft_walls.toml")
  string(REPLACE "=" ";" entry_parts "${entry}")
  list(GET entry_parts 0 image_name)
  list(GET entry_parts 1 image_source)
  set(image_file ${CUTBOX_IMAGE_DIR}/${image_name}.cbp)
  add_custom_command(
    OUTPUT ${image_file}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CUTBOX_IMAGE_DIR}
    COMMAND cutbox-param compile ${CMAKE_CURRENT_SOURCE_DIR}/${image_source} -o ${image_file}
    DEPENDS cutbox-param ${CMAKE_CURRENT_SOURCE_DIR}/${image_source} ${CMAKE_CURRENT_SOURCE_DIR}/profiles/novice.toml
            ${CMAKE_CURRENT_SOURCE_DIR}/profiles/expert.toml
    COMMENT "Compiling the parameter image ${image_name}.cbp from config/${image_source}"
    VERBATIM)
  file(CREATE_LINK ${image_file} ${cutbox_build_data}/config/${image_name}.cbp SYMBOLIC)
  list(APPEND cutbox_image_files ${image_file})
endforeach()
add_custom_target(cutbox_images ALL DEPENDS ${cutbox_image_files})
file(CREATE_LINK ${PROJECT_SOURCE_DIR}/host_tools ${cutbox_build_data}/host_tools SYMBOLIC)

# Install directories. A package (prefix /usr) puts the unit and the .network
# files where Debian's systemd reads a package's (/lib/systemd, the merged /usr
# makes it the same as /usr/lib/systemd); any other prefix keeps them under it.
# Other prefixes keep everything relative to the prefix, so that
# `cmake --install BUILD --prefix DIR` puts all of it under DIR (GNUInstallDirs
# makes etc and var absolute only for /usr).
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(cutbox_systemd_default /lib/systemd)
  set(cutbox_etc_dir ${CMAKE_INSTALL_FULL_SYSCONFDIR}/cutbox)
  set(cutbox_var_dir ${CMAKE_INSTALL_FULL_LOCALSTATEDIR}/lib/cutbox)
else()
  set(cutbox_systemd_default lib/systemd)
  set(cutbox_etc_dir ${CMAKE_INSTALL_SYSCONFDIR}/cutbox)
  set(cutbox_var_dir ${CMAKE_INSTALL_LOCALSTATEDIR}/lib/cutbox)
endif()
set(CUTBOX_SYSTEMD_DIR ${cutbox_systemd_default} CACHE PATH "Where system/ (the unit) and network/ (.network files) go")
set(cutbox_share ${CMAKE_INSTALL_DATADIR}/cutbox)

# The unit as installed: ExecStart names the installed daemon.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/cutbox.service cutbox_unit)
string(REPLACE "/usr/bin/cutbox " "${CMAKE_INSTALL_FULL_BINDIR}/cutbox " cutbox_unit "${cutbox_unit}")
string(REPLACE "/var/lib/cutbox/" "${CMAKE_INSTALL_FULL_LOCALSTATEDIR}/lib/cutbox/" cutbox_unit "${cutbox_unit}")
string(REPLACE "/etc/cutbox/" "${CMAKE_INSTALL_FULL_SYSCONFDIR}/cutbox/" cutbox_unit "${cutbox_unit}")
file(GENERATE OUTPUT ${CMAKE_BINARY_DIR}/systemd/system/cutbox.service CONTENT "${cutbox_unit}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS cutbox.service)
# The monitor's unit (docs/monitor.md) likewise.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/cutbox-monitor.service cutbox_monitor_unit)
string(REPLACE "/usr/bin/cutbox-monitor " "${CMAKE_INSTALL_FULL_BINDIR}/cutbox-monitor " cutbox_monitor_unit
               "${cutbox_monitor_unit}")
file(GENERATE OUTPUT ${CMAKE_BINARY_DIR}/systemd/system/cutbox-monitor.service CONTENT "${cutbox_monitor_unit}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS cutbox-monitor.service)

# The CAN FD links at the bit rates of the default image.
set(cutbox_network_dir ${CMAKE_BINARY_DIR}/systemd/network)
set(cutbox_network_files ${cutbox_network_dir}/80-cutbox-master.network ${cutbox_network_dir}/80-cutbox-slave.network)
add_custom_command(
  OUTPUT ${cutbox_network_files}
  COMMAND ${CUTBOX_PYTHON} ${PROJECT_SOURCE_DIR}/host_tools/params/gen_networkd.py
          --schema ${CMAKE_CURRENT_SOURCE_DIR}/params.toml --out-dir ${cutbox_network_dir}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/params.toml ${PROJECT_SOURCE_DIR}/host_tools/params/gen_networkd.py
          ${PROJECT_SOURCE_DIR}/host_tools/params/gen_params.py
  COMMENT "Writing the CAN FD .network files from config/params.toml"
  VERBATIM)
add_custom_target(cutbox_network ALL DEPENDS ${cutbox_network_files})

install(FILES cutbox.dbc params.toml models.toml DESTINATION ${cutbox_share}/config COMPONENT runtime)
install(FILES profiles/emulator.toml profiles/novice.toml profiles/expert.toml
        DESTINATION ${cutbox_share}/config/profiles COMPONENT runtime)
install(FILES examples/soft_walls.toml DESTINATION ${cutbox_share}/config/examples COMPONENT runtime)
# The public TEST keys: the emulator's and the simulators' (cutbox-keys refuses
# them for a cell; the daemon exits 4 on them without --emulator).
install(FILES test.keys DESTINATION ${cutbox_share}/config COMPONENT runtime)
install(FILES ${cutbox_image_files} DESTINATION ${cutbox_share}/config COMPONENT runtime)
install(FILES ${CMAKE_BINARY_DIR}/systemd/system/cutbox.service ${CMAKE_BINARY_DIR}/systemd/system/cutbox-monitor.service
        DESTINATION ${CUTBOX_SYSTEMD_DIR}/system COMPONENT runtime)
install(FILES ${cutbox_network_files} DESTINATION ${CUTBOX_SYSTEMD_DIR}/network COMPONENT runtime)

# The Python the installed tools run (cutbox-trial runs cutbox-analyze; every
# Python tool's --version reads the schema through gen_params.py).
set(cutbox_py_exclude PATTERN "__pycache__" EXCLUDE PATTERN "*.pyc" EXCLUDE)
install(PROGRAMS ${PROJECT_SOURCE_DIR}/host_tools/analysis/cutbox-analyze
                 ${PROJECT_SOURCE_DIR}/host_tools/analysis/cutbox-report
                 ${PROJECT_SOURCE_DIR}/host_tools/analysis/cutbox-study
        DESTINATION ${cutbox_share}/host_tools/analysis COMPONENT runtime)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/host_tools/analysis/cutbox_analysis
        DESTINATION ${cutbox_share}/host_tools/analysis COMPONENT runtime ${cutbox_py_exclude})
install(PROGRAMS ${PROJECT_SOURCE_DIR}/host_tools/doctor/cutbox-doctor
        DESTINATION ${cutbox_share}/host_tools/doctor COMPONENT runtime)
# The monitor: its modules and its page (the vendored uPlot file with its licence).
install(PROGRAMS ${PROJECT_SOURCE_DIR}/host_tools/monitor/cutbox-monitor
        DESTINATION ${cutbox_share}/host_tools/monitor COMPONENT runtime)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/host_tools/monitor/cutbox_monitor ${PROJECT_SOURCE_DIR}/host_tools/monitor/web
        DESTINATION ${cutbox_share}/host_tools/monitor COMPONENT runtime ${cutbox_py_exclude})
install(PROGRAMS ${PROJECT_SOURCE_DIR}/host_tools/support/cutbox_version.py
        DESTINATION ${cutbox_share}/host_tools/support COMPONENT runtime)
install(PROGRAMS ${PROJECT_SOURCE_DIR}/host_tools/params/gen_params.py
                 ${PROJECT_SOURCE_DIR}/host_tools/params/gen_networkd.py
        DESTINATION ${cutbox_share}/host_tools/params COMPONENT runtime)
# The commit the Python tools' --version names where there is no git work tree
# (rtos_shim/version.cmake writes it beside version_generated.cc).
install(FILES ${CMAKE_BINARY_DIR}/share/cutbox/commit DESTINATION ${cutbox_share} COMPONENT runtime)

# The parameter store's and the keys' directories: root-only keys.
install(DIRECTORY DESTINATION ${cutbox_var_dir} COMPONENT runtime)
install(DIRECTORY DESTINATION ${cutbox_etc_dir} COMPONENT runtime
        DIRECTORY_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE)

# Documentation.
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)
file(GLOB cutbox_docs ${PROJECT_SOURCE_DIR}/docs/*.md)
install(FILES ${cutbox_docs} DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs COMPONENT runtime)

# Manual pages, from each program's --help and --version (help2man, at build
# time; skipped with a note when help2man is missing: the package then lacks
# them, which lintian reports). Installed as share/man/man1/<tool>.1.gz.
find_program(CUTBOX_HELP2MAN help2man)
find_program(CUTBOX_GZIP_MAN gzip)
set(cutbox_man_pages
    "cutbox=the cutbox daemon: the 1 kHz control loop between a haptic master and a robot arm over CAN FD"
    "cutbox-param=compile, show, verify and flash cutbox parameter images"
    "cutbox-keys=generate, show, rotate and install cutbox link keys"
    "cutbox-console=the cutbox operator console on the bus: engage, disengage, reset, tare, profile, status"
    "cutbox-sim=a simulated cutbox device node (master or slave) on a CAN FD interface"
    "cutbox-record=record CAN FD interfaces in candump -L format"
    "cutbox-conformance=check a device node against the cutbox device contract"
    "cutbox-dbc=print the cutbox CAN database from the protocol table"
    "cutbox-frames=firmware-encoded cutbox frames for seeded random values"
    "cutbox-busload=worst-case load of the cutbox CAN FD buses"
    "cutbox-law=evaluate one cutbox control law on CSV input"
    "cutbox-faults=the cutbox fault-injection matrix in simulated time"
    "cutbox-trial=one trial of the simulated cutting experiment"
    "cutbox-replay=replay a candump log through the cutbox box step"
    "cutbox-soak=hours of simulated cutbox operation"
    "cutbox-demo=the cutbox closed-loop cut in simulated time"
    "cutbox-doctor=check a real-time PC against what the cutbox box needs"
    "cutbox-analyze=the metrics of one cutbox trial log"
    "cutbox-monitor=watch the cutbox box live: web page, journal events, Prometheus metrics")
if(CUTBOX_HELP2MAN AND CUTBOX_GZIP_MAN AND NOT CUTBOX_SANITIZE AND NOT CUTBOX_UBSAN_ONLY)
  set(cutbox_man_dir ${CMAKE_BINARY_DIR}/man/man1)
  set(cutbox_man_files)
  foreach(entry IN LISTS cutbox_man_pages)
    string(FIND "${entry}" "=" eq)
    string(SUBSTRING "${entry}" 0 ${eq} man_tool)
    math(EXPR eq "${eq} + 1")
    string(SUBSTRING "${entry}" ${eq} -1 man_name)
    if(man_tool STREQUAL "cutbox-doctor")
      set(man_exe ${PROJECT_SOURCE_DIR}/host_tools/doctor/cutbox-doctor)
      set(man_dep ${man_exe})
    elseif(man_tool STREQUAL "cutbox-analyze")
      set(man_exe ${PROJECT_SOURCE_DIR}/host_tools/analysis/cutbox-analyze)
      set(man_dep ${man_exe})
    elseif(man_tool STREQUAL "cutbox-monitor")
      set(man_exe ${PROJECT_SOURCE_DIR}/host_tools/monitor/cutbox-monitor)
      set(man_dep ${man_exe})
    else()
      set(man_exe $<TARGET_FILE:${man_tool}>)
      set(man_dep ${man_tool})
    endif()
    set(man_file ${cutbox_man_dir}/${man_tool}.1)
    add_custom_command(
      OUTPUT ${man_file}.gz
      COMMAND ${CMAKE_COMMAND} -E make_directory ${cutbox_man_dir}
      COMMAND ${CUTBOX_HELP2MAN} --no-info --no-discard-stderr --section 1 --source cutbox
              --name "${man_name}" --output ${man_file} ${man_exe}
      COMMAND ${CUTBOX_GZIP_MAN} -9nf ${man_file}
      DEPENDS ${man_dep}
      COMMENT "Writing the manual page of ${man_tool} (help2man)"
      VERBATIM)
    list(APPEND cutbox_man_files ${man_file}.gz)
  endforeach()
  add_custom_target(cutbox_man ALL DEPENDS ${cutbox_man_files})
  install(FILES ${cutbox_man_files} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1 COMPONENT runtime)
elseif(NOT CUTBOX_HELP2MAN)
  message(STATUS "help2man not found: no manual pages (host_tools/setup installs it)")
endif()
