// Where a cutbox program finds its data (the DBC, the parameter sources, the
// models, the default images, the Python analysis it runs), whether it runs
// from an install or from a build tree; never a source path compiled in.
//
// The data directory is <prefix>/share/cutbox, where <prefix> is the directory
// above the one holding the running executable (/proc/self/exe, symbolic links
// resolved): /usr/bin/cutbox-trial -> /usr/share/cutbox. A build tree has the
// same layout: <build>/bin next to <build>/share/cutbox, whose entries the
// configure step links to the source tree (CMakeLists.txt). Inside it the
// layout is the repository's: config/ (params.toml, profiles/, models.toml,
// cutbox.dbc, the compiled images) and host_tools/ (analysis, support, params).
// $CUTBOX_DATA_DIR, when set and not empty, overrides it (a relocated install,
// a test).
// Host side and start-up only: allocates; never inside the loop.
#pragma once

#include <string>

namespace cutbox::paths {

/// The data directory (see above), without a trailing slash. Empty when the
/// executable's own path cannot be read (no /proc) and $CUTBOX_DATA_DIR is unset.
std::string data_dir();

/// data_dir() + "/" + relative ("config/models.toml").
std::string data_file(const std::string& relative);

}  // namespace cutbox::paths
