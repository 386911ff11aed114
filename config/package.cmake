# The Debian package (cpack -G DEB in a build configured with
# CMAKE_INSTALL_PREFIX=/usr, as the presets are): the runtime component, the
# node kit (headers, static libraries, the CMake package) in the same package,
# since a gateway is built on the real-time PC it runs on.
# Run lintian on the result: host_tools/package/lintian-check (tests/package).

# The Debian files a package's doc directory must carry.
set(cutbox_pkg_dir ${CMAKE_BINARY_DIR}/package)
file(MAKE_DIRECTORY ${cutbox_pkg_dir})
file(WRITE ${cutbox_pkg_dir}/copyright
"Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/
Upstream-Name: cutbox
Comment: No licence has been granted yet: until one is, all rights are reserved.

Files: *
Copyright: 2026 the cutbox engineers
License: proprietary
 All rights reserved. No licence to copy, modify or distribute is granted.
")
string(TIMESTAMP cutbox_pkg_date "%a, %d %b %Y %H:%M:%S +0000" UTC)
file(WRITE ${cutbox_pkg_dir}/changelog
"cutbox (${PROJECT_VERSION}) unstable; urgency=medium

  * Built from the cutbox sources with CPack; the history is the git log.

 -- cutbox engineers <cutbox@example.org>  ${cutbox_pkg_date}
")
find_program(CUTBOX_GZIP gzip)
if(CUTBOX_GZIP)
  execute_process(COMMAND ${CUTBOX_GZIP} -9nf ${cutbox_pkg_dir}/changelog RESULT_VARIABLE gz_rc)
  if(gz_rc EQUAL 0)
    install(FILES ${cutbox_pkg_dir}/changelog.gz ${cutbox_pkg_dir}/copyright
            DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)
  endif()
endif()

set(CPACK_PACKAGE_NAME cutbox)
set(CPACK_PACKAGE_VENDOR "cutbox engineers")
set(CPACK_PACKAGE_CONTACT "cutbox engineers <cutbox@example.org>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "haptic shared-control cutting controller box (1 kHz CAN FD loop)")
set(CPACK_PACKAGE_DESCRIPTION "The cutbox daemon and its tools: a statically allocated 1 kHz control loop
between a haptic master and a robot arm holding a blade, over CAN FD, with
the three control modes of Rahal et al. (IROS 2019), watchdogs, force limits
and authenticated frames; the parameter and key tools, the device simulators,
the conformance tool, the bring-up check (cutbox-doctor), the systemd unit and
the CAN FD network files, and the node kit for device gateways.")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_GENERATOR DEB)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_PACKAGE_HOMEPAGE "https://example.org/cutbox")
# The shared libraries the binaries link (libc6, libstdc++6, libgcc-s1,
# libnettle8) from dpkg-shlibdeps; python3 for the Python tools. What only some
# tools use is recommended: the analysis's numpy, scipy, pandas, matplotlib,
# statsmodels, python-can and canmatrix; the doctor's cyclictest (rt-tests);
# the monitor's prometheus-client (/metrics) and systemd (the journal; without it
# the monitor says so and writes its events as JSON Lines only);
# can-utils and iproute2 for bring-up by hand.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "python3")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS
    "rt-tests, iproute2, can-utils, python3-numpy, python3-scipy, python3-pandas, python3-matplotlib, python3-statsmodels, python3-can, python3-canmatrix, python3-prometheus-client, python3-systemd")
# A gateway built against the node kit (find_package(cutbox)) needs a compiler
# and the kit's own dependencies' headers.
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "systemd, cmake, g++, pkg-config, libeigen3-dev, nettle-dev")
set(CPACK_INSTALL_DEFAULT_DIRECTORY_PERMISSIONS
    OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
include(CPack)
