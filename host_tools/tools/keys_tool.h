// The parts of cutbox-keys (cutbox_keys.cc): files written atomically with their
// mode (keys_files.cc) and the commands (keys_commands.cc). Host side.
#pragma once

#include <sys/types.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "cutbox/auth.h"

namespace cutbox::keys_tool {

inline constexpr const char* kProg = "cutbox-keys";

/// n bytes from getrandom(2) (waits for the kernel's pool once); false with why.
bool random_key(std::uint8_t* out, std::size_t n, std::string* why);

/// The directory of path ("." for a bare name).
std::string dir_of(const std::string& path);
/// "0600" and the like.
std::string mode_text(mode_t m);

struct WriteSpec {
  mode_t mode = 0600;
  bool replace = false;  ///< rename over an existing file (else: refuse it)
  bool chown = false;    ///< fchown to uid:gid
  uid_t uid = 0;
  gid_t gid = 0;
};

/// Writes text to a temp file beside path (O_CREAT|O_EXCL by mkostemp, its mode
/// set with fchmod: the umask plays no part), fsyncs it and renames it to path.
bool write_store_file(const std::string& path, const std::string& text, const WriteSpec& spec, std::string* error);

/// Creates the missing directories of dir, each 0700 (whatever the umask).
bool make_dirs(const std::string& dir, std::string* error);

/// "master,slave" into links; false with why (a usage error).
bool parse_links(const std::string& list, std::vector<auth::Link>* out, std::string* why);

// The commands; each returns the exit code.
int cmd_generate(const std::string& out_path, const std::vector<auth::Link>& links, bool force);
int cmd_show(const std::string& path);
int cmd_fingerprint(const std::string& path, auth::Link l);
int cmd_rotate(const std::string& path, auth::Link l);
int cmd_install(const std::string& src, const std::string& dest, bool allow_test);
int cmd_test_store(const std::string& out_path, bool force);

}  // namespace cutbox::keys_tool
