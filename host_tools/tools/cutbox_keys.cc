// cutbox-keys: the link key store tool (DESIGN.md "Security profile",
// drivers/key_store.h for the file format).
//
//   cutbox-keys generate --out PATH [--links master,slave,console] [--force]
//   cutbox-keys show PATH
//   cutbox-keys rotate PATH --link L
//   cutbox-keys install SRC [--dest /etc/cutbox/cutbox.keys] [--allow-test-keys]
//   cutbox-keys test-store --out PATH [--force]
//   cutbox-keys fingerprint PATH --link L
//
// Keys are 128 bits from getrandom(2) without GRND_NONBLOCK (it waits until the
// kernel's pool is initialised, then never blocks): the OS random source, and
// nothing weaker if it fails (the tool then writes nothing). Key IDs start at 1;
// rotate gives one link a key under key ID + 1 (up to 255). The tool prints key
// IDs and fingerprints (auth::fingerprint: the first 8 bytes of a CMAC under the
// key, which reveal nothing of it), never a key.
//
// Files: written to a temp file in the destination's directory (created
// O_CREAT|O_EXCL, then fchmod'ed 0600 whatever the umask, written, fsync'ed),
// then renamed into place, so a reader sees the old file or the new one, never
// half of one. generate and test-store never replace an existing file (an
// atomic no-replace rename: renameat2 RENAME_NOREPLACE, or link(2) where the
// file system lacks it) unless --force; rotate and install replace it.
// install creates the destination's missing directories 0700, writes the file
// 0600 and, run as root, owned by root:root.
//
// Reading (show, rotate, install, fingerprint): the daemon's rule,
// load_key_store_test_exempt(): a store must be readable by its owner only,
// except the TEST store, whose keys are public (config/test.keys, committed,
// is 0644 in a checkout). The TEST keys are for the emulator, the vcan harness
// and the tests: show warns about them, install refuses them without
// --allow-test-keys, rotate refuses to mix them with secret keys.
//
// Exit status: 0 done, 1 refused or failed (the reason on stderr, nothing
// written), 2 usage error (the usage on stderr). --help: the usage on stdout, 0.
// The files and the commands are in keys_files.cc and keys_commands.cc.
#include <algorithm>
#include <string>
#include <vector>

#include "command_line.h"
#include "cutbox/auth.h"
#include "key_store.h"
#include "keys_tool.h"

namespace {

namespace cli = cutbox::cli;
namespace kt = cutbox::keys_tool;
using cutbox::auth::Link;

constexpr const char* kDefaultDest = "/etc/cutbox/cutbox.keys";

constexpr const char* kSynopsis =
    "cutbox-keys generate --out PATH [--links master,slave,console] [--force]\n"
    "cutbox-keys show PATH\n"
    "cutbox-keys rotate PATH --link master|slave|console\n"
    "cutbox-keys install SRC [--dest /etc/cutbox/cutbox.keys] [--allow-test-keys]\n"
    "cutbox-keys test-store --out PATH [--force]\n"
    "cutbox-keys fingerprint PATH --link master|slave|console";
constexpr const char* kFooter =
    "Options take '--opt value' or '--opt=value'. A store must be readable by its owner only\n"
    "(the TEST store aside: its keys are public). Exit 0 done, 1 refused or failed, 2 usage.";

const std::vector<std::string> kCommands = {"generate", "show", "rotate", "install", "test-store", "fingerprint"};

// A value that must not be empty ("--out ''").
CLI::Validator non_empty() {
  return {[](const std::string& v) { return v.empty() ? std::string("needs a value") : std::string(); }, ""};
}

CLI::Option* add_value(CLI::App* app, const std::string& name, std::string& into, const std::string& type,
                       const std::string& help) {
  return app->add_option(name, into, help)->type_name(type)->check(non_empty());
}

CLI::Option* add_flag(CLI::App* app, const std::string& name, bool& into, const std::string& help) {
  return app->add_flag(name, into, help)->disable_flag_override();
}

}  // namespace

int main(int argc, char** argv) {
  auto app = cli::make_app(kt::kProg, kSynopsis, "", kFooter);
  std::string path;
  std::string out;
  std::string links;
  std::string link;
  std::string dest = kDefaultDest;
  bool force = false;
  bool allow_test = false;
  const auto sub = [&](const char* name, const char* synopsis, const char* what) {
    return cli::add_subcommand(*app, name, std::string("cutbox-keys ") + name + synopsis, what, kFooter);
  };
  CLI::App* generate = sub("generate", " --out PATH [--links master,slave,console] [--force]",
                           "128-bit keys from getrandom(2), key ID 1, into a new file (mode 0600;\n"
                           "--force replaces an existing one); prints key IDs and fingerprints");
  add_value(generate, "--out", out, "PATH", "The new store")->required();
  add_value(generate, "--links", links, "LIST", "The links, separated by commas (default master,slave,console)");
  add_flag(generate, "--force", force, "Replace an existing file");
  CLI::App* show = sub("show", " PATH", "the links, key IDs and fingerprints of a store (never the keys)");
  show->add_option("PATH", path, "The store")->required();
  CLI::App* rotate = sub("rotate", " PATH --link master|slave|console",
                         "a fresh key for one link under key ID + 1 (up to 255), the others unchanged");
  rotate->add_option("PATH", path, "The store")->required();
  add_value(rotate, "--link", link, "L", "master, slave or console")->required();
  CLI::App* install = sub("install", " SRC [--dest /etc/cutbox/cutbox.keys] [--allow-test-keys]",
                          "copies a store to the box (default /etc/cutbox/cutbox.keys, directory 0700,\n"
                          "file 0600, root-owned when run as root): the unit's LoadCredential= reads it");
  install->add_option("SRC", path, "The store to install")->required();
  add_value(install, "--dest", dest, "PATH", "Where (default /etc/cutbox/cutbox.keys)");
  add_flag(install, "--allow-test-keys", allow_test, "Install the public TEST keys (an emulator only)");
  CLI::App* test_store = sub("test-store", " --out PATH [--force]",
                             "the fixed, public TEST keys (emulator, vcan harness, tests): config/test.keys");
  add_value(test_store, "--out", out, "PATH", "The file to write")->required();
  add_flag(test_store, "--force", force, "Replace an existing file");
  CLI::App* fingerprint =
      sub("fingerprint", " PATH --link master|slave|console", "one link's fingerprint (16 hex digits), for scripts");
  fingerprint->add_option("PATH", path, "The store")->required();
  add_value(fingerprint, "--link", link, "L", "master, slave or console")->required();

  if (argc < 2) {
    return cli::usage_error(*app, "missing command");
  }
  const std::string cmd = argv[1];
  if (cmd[0] != '-' && std::find(kCommands.begin(), kCommands.end(), cmd) == kCommands.end()) {
    return cli::usage_error(*app, "unknown command '" + cmd + "'");
  }
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }
  std::string bad;
  if (generate->parsed()) {
    std::vector<Link> chosen = {Link::kMaster, Link::kSlave, Link::kConsole};
    if (!links.empty()) {
      chosen.clear();
      if (!kt::parse_links(links, &chosen, &bad)) return cli::usage_error(*generate, bad);
    }
    return kt::cmd_generate(out, chosen, force);
  }
  if (test_store->parsed()) return kt::cmd_test_store(out, force);
  if (show->parsed()) return kt::cmd_show(path);
  if (install->parsed()) return kt::cmd_install(path, dest, allow_test);
  CLI::App* with_link = rotate->parsed() ? rotate : fingerprint->parsed() ? fingerprint : nullptr;
  if (with_link == nullptr) {
    return cli::usage_error(*app, "missing command");
  }
  Link l{};
  if (!cutbox::parse_link(link, &l)) {
    return cli::usage_error(*with_link, "--link: unknown link '" + link + "' (master, slave or console)");
  }
  return with_link == rotate ? kt::cmd_rotate(path, l) : kt::cmd_fingerprint(path, l);
}
