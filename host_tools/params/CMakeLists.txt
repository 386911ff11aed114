# Parameter text (error messages) and TOML parameter sources (the tools' --params).
add_library(cutbox_params_host STATIC
  param_text.cc
  param_source.cc)
target_include_directories(cutbox_params_host PUBLIC ${CUTBOX_HOST_TOOLS_DIR})
target_include_directories(cutbox_params_host SYSTEM PRIVATE ${TOMLPLUSPLUS_INCLUDE_DIR})
target_compile_definitions(cutbox_params_host PRIVATE TOML_HEADER_ONLY=1)
target_link_libraries(cutbox_params_host PUBLIC cutbox_firmware PRIVATE cutbox_warnings)
