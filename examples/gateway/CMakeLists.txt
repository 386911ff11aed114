# An example gateway built on the installed cutbox node kit, outside cutbox's
# own build (docs/bringup.md):
#   cmake -S examples/gateway -B build/gateway -DCMAKE_PREFIX_PATH=/usr   # where cutbox is installed
#   cmake --build build/gateway
#   build/gateway/cutbox-example-gateway --role slave --if can1 --image /usr/share/cutbox/config/default.cbp
# CI builds it against the package installed into a scratch root and runs
# cutbox-conformance on it over vcan (tests/package).
cmake_minimum_required(VERSION 3.25)
project(cutbox_example_gateway LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(cutbox 0.1 REQUIRED)

add_executable(cutbox-example-gateway gateway.cc)
target_link_libraries(cutbox-example-gateway PRIVATE cutbox::node)
target_compile_options(cutbox-example-gateway PRIVATE -Wall -Wextra)
