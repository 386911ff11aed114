# Benchmarks of one control cycle (host_tools/bench/run-bench runs them).
# core_bench: Google Benchmark (Debian libbenchmark-dev 1.7).
# core_step_count: the same source with its own main() (CUTBOX_CORE_STEP_COUNT),
# no benchmark library, for instruction counts under callgrind.
find_package(benchmark REQUIRED)

add_executable(core_bench core_bench.cc)
target_link_libraries(core_bench PRIVATE cutbox_firmware cutbox_sim cutbox_drivers cutbox_warnings
                      benchmark::benchmark benchmark::benchmark_main)
target_include_directories(core_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/unit)

add_executable(core_step_count core_bench.cc)
target_compile_definitions(core_step_count PRIVATE CUTBOX_CORE_STEP_COUNT)
target_link_libraries(core_step_count PRIVATE cutbox_firmware cutbox_sim cutbox_drivers cutbox_warnings)
target_include_directories(core_step_count PRIVATE ${PROJECT_SOURCE_DIR}/tests/unit)

# Smoke (ctest label unit, not a timing): every core_step_count mode runs a few
# cycles and stays in its state (exit 1 otherwise): the Box runs keyed (the public TEST keys).
foreach(args "200 T core" "200 T box" "200 U box" "200 C box" "200 IDLE box" "200 ENGAGE box" "200 FAULT box"
             "100 MAC seal" "100 MAC verify" "100 MAC cycle" "20 FLOOD wrongmac" "20 FLOOD hellos")
  string(REPLACE " " "_" name "${args}")
  separate_arguments(argv UNIX_COMMAND "${args}")
  add_test(NAME bench_smoke_${name} COMMAND core_step_count ${argv})
  set_tests_properties(bench_smoke_${name} PROPERTIES LABELS unit TIMEOUT 120)
endforeach()
