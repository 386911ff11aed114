// cutbox-keys: the link key store tool (issue 12; DESIGN.md "Security profile",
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
#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "cutbox/auth.h"
#include "key_store.h"
#include "os_error.h"

namespace {

using cutbox::KeyRing;
using cutbox::KeyStore;
using cutbox::auth::Link;

constexpr const char* kProg = "cutbox-keys";
constexpr const char* kDefaultDest = "/etc/cutbox/cutbox.keys";
constexpr std::uint8_t kMaxKeyId = 255;

constexpr const char* kUsage =
    "usage: cutbox-keys generate --out PATH [--links master,slave,console] [--force]\n"
    "       cutbox-keys show PATH\n"
    "       cutbox-keys rotate PATH --link master|slave|console\n"
    "       cutbox-keys install SRC [--dest /etc/cutbox/cutbox.keys] [--allow-test-keys]\n"
    "       cutbox-keys test-store --out PATH [--force]\n"
    "       cutbox-keys fingerprint PATH --link master|slave|console\n"
    "  generate     128-bit keys from getrandom(2), key ID 1, into a new file (mode 0600;\n"
    "               --force replaces an existing one); prints key IDs and fingerprints\n"
    "  show         the links, key IDs and fingerprints of a store (never the keys)\n"
    "  rotate       a fresh key for one link under key ID + 1 (up to 255), the others unchanged\n"
    "  install      copies a store to the box (default /etc/cutbox/cutbox.keys, directory 0700,\n"
    "               file 0600, root-owned when run as root): the unit's LoadCredential= reads it\n"
    "  test-store   the fixed, public TEST keys (emulator, vcan harness, tests): config/test.keys\n"
    "  fingerprint  one link's fingerprint (16 hex digits), for scripts\n"
    "  Options take '--opt value' or '--opt=value'. A store must be readable by its owner only\n"
    "  (the TEST store aside: its keys are public). Exit 0 done, 1 refused or failed, 2 usage.\n";

int usage_error(const std::string& what) {
  std::fprintf(stderr, "%s: %s\n%s", kProg, what.c_str(), kUsage);
  return 2;
}

int fail(const std::string& what) {
  std::fprintf(stderr, "%s: %s\n", kProg, what.c_str());
  return 1;
}

void wipe_store(KeyStore* s) noexcept { cutbox::auth::wipe(s, sizeof *s); }
void wipe_text(std::string* t) noexcept {
  cutbox::auth::wipe(t->data(), t->size());
  t->clear();
}

// ---- the OS random source

bool random_key(std::uint8_t* out, std::size_t n, std::string* why) {
  std::size_t got = 0;
  while (got < n) {
    const ssize_t r = ::getrandom(out + got, n - got, 0U);
    if (r < 0) {
      if (errno == EINTR) {
        continue;
      }
      *why = "getrandom(2): " + cutbox::errno_text(errno);
      return false;
    }
    got += static_cast<std::size_t>(r);
  }
  return true;
}

// ---- files

std::string dir_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  if (slash == std::string::npos) {
    return ".";
  }
  return slash == 0 ? "/" : path.substr(0, slash);
}

std::string base_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::string mode_text(mode_t m) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", static_cast<unsigned>(m & 07777U));
  return buf;
}

struct WriteSpec {
  mode_t mode = 0600;
  bool replace = false;  ///< rename over an existing file (else: refuse it)
  bool chown = false;    ///< fchown to uid:gid
  uid_t uid = 0;
  gid_t gid = 0;
};

bool write_all(int fd, const std::string& text) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t w = ::write(fd, text.data() + done, text.size() - done);
    if (w < 0) {
      if (errno == EINTR) {
        continue;
      }
      return false;
    }
    done += static_cast<std::size_t>(w);
  }
  return true;
}

// Puts tmp at path without replacing an existing file: EEXIST when there is one.
int rename_noreplace(const std::string& tmp, const std::string& path) {
  if (::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, path.c_str(), RENAME_NOREPLACE) == 0) {
    return 0;
  }
  if (errno != EINVAL && errno != ENOSYS) {
    return errno;
  }
  // A file system without RENAME_NOREPLACE: link(2) fails with EEXIST just as atomically.
  if (::link(tmp.c_str(), path.c_str()) != 0) {
    return errno;
  }
  ::unlink(tmp.c_str());
  return 0;
}

// Writes text to a temp file beside path (O_CREAT|O_EXCL by mkostemp, its mode
// set with fchmod: the umask plays no part), fsyncs it and renames it to path.
bool write_store_file(const std::string& path, const std::string& text, const WriteSpec& spec, std::string* error) {
  const std::string dir = dir_of(path);
  std::string tmp = dir + "/." + base_of(path) + ".tmp-XXXXXX";
  std::vector<char> name(tmp.begin(), tmp.end());
  name.push_back('\0');
  const int fd = ::mkostemp(name.data(), O_CLOEXEC);
  if (fd < 0) {
    *error = "cannot create a temp file in " + dir + ": " + cutbox::errno_text(errno);
    return false;
  }
  tmp = name.data();
  const auto give_up = [&](const std::string& what, int err) {
    *error = what + ": " + cutbox::errno_text(err);
    ::close(fd);
    ::unlink(tmp.c_str());
    return false;
  };
  if (::fchmod(fd, spec.mode) != 0) {
    return give_up("fchmod " + tmp, errno);
  }
  if (spec.chown && ::fchown(fd, spec.uid, spec.gid) != 0) {
    return give_up("fchown " + tmp, errno);
  }
  if (!write_all(fd, text)) {
    return give_up("write " + tmp, errno);
  }
  if (::fsync(fd) != 0) {
    return give_up("fsync " + tmp, errno);
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    *error = "close " + tmp + ": " + cutbox::errno_text(err);
    return false;
  }
  const int err = spec.replace ? (::rename(tmp.c_str(), path.c_str()) == 0 ? 0 : errno) : rename_noreplace(tmp, path);
  if (err != 0) {
    ::unlink(tmp.c_str());
    *error = err == EEXIST ? path + " exists: not replaced (--force replaces it)"
                           : "rename to " + path + ": " + cutbox::errno_text(err);
    return false;
  }
  // The rename itself made durable (best effort: a directory that cannot be opened still has the file).
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return true;
}

// Creates the missing directories of dir, each 0700 (whatever the umask).
bool make_dirs(const std::string& dir, std::string* error) {
  struct stat st {};
  if (::stat(dir.c_str(), &st) == 0) {
    if (!S_ISDIR(st.st_mode)) {
      *error = dir + " is not a directory";
      return false;
    }
    return true;
  }
  if (errno != ENOENT) {
    *error = dir + ": " + cutbox::errno_text(errno);
    return false;
  }
  const std::string parent = dir_of(dir);
  if (parent != dir && !make_dirs(parent, error)) {
    return false;
  }
  if (::mkdir(dir.c_str(), 0700) != 0 && errno != EEXIST) {
    *error = "mkdir " + dir + ": " + cutbox::errno_text(errno);
    return false;
  }
  if (::chmod(dir.c_str(), 0700) != 0) {
    *error = "chmod 0700 " + dir + ": " + cutbox::errno_text(errno);
    return false;
  }
  return true;
}

// ---- stores

bool load(const std::string& path, KeyStore* out, std::string* error) {
  return cutbox::load_key_store_test_exempt(path, out, error);
}

std::string test_keys_of(const KeyStore& s) {
  const KeyStore t = cutbox::test_key_store();
  std::string names;
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    if (s.links[i].present && s.links[i].key == t.links[i].key) {
      names += std::string(names.empty() ? "" : ", ") + cutbox::link_name(static_cast<Link>(i));
    }
  }
  return names;
}

void print_links(const KeyStore& s) {
  KeyRing ring(s);
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    const auto l = static_cast<Link>(i);
    if (ring.has(l)) {
      std::printf("  %-8s key ID %3u  fingerprint %s\n", cutbox::link_name(l), static_cast<unsigned>(ring.key_id(l)),
                  ring.fingerprint_hex(l).c_str());
    } else {
      std::printf("  %-8s (no key)\n", cutbox::link_name(l));
    }
  }
}

// format_key_store() without its leading comment lines (the TEST store has its own).
std::string without_leading_comments(std::string text) {
  while (!text.empty() && text[0] == '#') {
    const std::size_t nl = text.find('\n');
    text = nl == std::string::npos ? std::string() : text.substr(nl + 1);
  }
  return text;
}

bool parse_links(const std::string& list, std::vector<Link>* out, std::string* why) {
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t comma = list.find(',', start);
    const std::string name = list.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    Link l{};
    if (!cutbox::parse_link(name, &l)) {
      *why = "--links: unknown link '" + name + "' (master, slave, console, separated by commas)";
      return false;
    }
    for (const Link seen : *out) {
      if (seen == l) {
        *why = "--links: " + name + " given twice";
        return false;
      }
    }
    out->push_back(l);
    if (comma == std::string::npos) {
      break;
    }
    start = comma + 1;
  }
  return true;
}

// ---- commands

int cmd_generate(const std::string& out_path, const std::vector<Link>& links, bool force) {
  KeyStore s;
  std::string why;
  for (const Link l : links) {
    cutbox::LinkKey& k = s.link(l);
    if (!random_key(k.key.data(), k.key.size(), &why)) {
      wipe_store(&s);
      return fail("no keys from the OS random source (" + why + "): nothing written");
    }
    k.present = true;
    k.key_id = 1;
  }
  std::string text = cutbox::format_key_store(s);
  WriteSpec spec;
  spec.replace = force;
  const bool ok = write_store_file(out_path, text, spec, &why);
  wipe_text(&text);
  if (!ok) {
    wipe_store(&s);
    return fail(why);
  }
  std::printf("%s: %zu link key(s) from getrandom(2), key ID 1, mode 0600\n", out_path.c_str(), links.size());
  print_links(s);
  wipe_store(&s);
  return 0;
}

int cmd_show(const std::string& path) {
  KeyStore s;
  std::string why;
  if (!load(path, &s, &why)) {
    return fail(why);
  }
  struct stat st {};
  const std::string mode = ::stat(path.c_str(), &st) == 0 ? ", mode " + mode_text(st.st_mode) : "";
  std::printf("%s: cutbox-keys v1%s\n", path.c_str(), mode.c_str());
  print_links(s);
  const std::string test = test_keys_of(s);
  if (!test.empty()) {
    std::fflush(stdout);
    std::fprintf(stderr,
                 "%s: warning: %s holds the public TEST keys (%s): for the emulator, the vcan harness and the tests "
                 "only; the daemon refuses them without --emulator\n",
                 kProg, path.c_str(), test.c_str());
  }
  wipe_store(&s);
  return 0;
}

int cmd_fingerprint(const std::string& path, Link l) {
  KeyStore s;
  std::string why;
  if (!load(path, &s, &why)) {
    return fail(why);
  }
  KeyRing ring(s);
  wipe_store(&s);
  if (!ring.has(l)) {
    return fail(path + " holds no key for the " + cutbox::link_name(l) + " link");
  }
  std::printf("%s\n", ring.fingerprint_hex(l).c_str());
  return 0;
}

int cmd_rotate(const std::string& path, Link l) {
  KeyStore s;
  std::string why;
  if (!load(path, &s, &why)) {
    return fail(why);
  }
  const std::string name = cutbox::link_name(l);
  const auto refuse = [&](const std::string& what) {
    wipe_store(&s);
    return fail(what);
  };
  const std::string test = test_keys_of(s);
  if (!test.empty()) {
    return refuse(path + " holds the public TEST keys (" + test +
                  "): rotate makes secret keys and does not mix them with public ones; make a store with "
                  "'cutbox-keys generate'");
  }
  cutbox::LinkKey& k = s.link(l);
  if (!k.present) {
    return refuse(path + " holds no key for the " + name + " link: nothing to rotate (generate makes a store with " +
                  "--links)");
  }
  if (k.key_id >= kMaxKeyId) {
    return refuse("the " + name + " key of " + path + " has key ID 255, the last one: it cannot be rotated; make a " +
                  "store with 'cutbox-keys generate' (key ID 1) and install it on the box and on every node");
  }
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    return refuse(path + ": " + cutbox::errno_text(errno));
  }
  std::string old_fp;
  {
    KeyRing ring(s);
    old_fp = ring.fingerprint_hex(l);
  }
  const unsigned old_id = k.key_id;
  if (!random_key(k.key.data(), k.key.size(), &why)) {
    return refuse("no key from the OS random source (" + why + "): " + path + " unchanged");
  }
  k.key_id = static_cast<std::uint8_t>(old_id + 1U);
  std::string text = cutbox::format_key_store(s);
  WriteSpec spec;
  spec.replace = true;
  spec.mode = (st.st_mode & 0600U) | 0400U;  // the owner's bits as they were (0600 or 0400)
  if (::geteuid() == 0) {                    // root rotating a file: it keeps its owner
    spec.chown = true;
    spec.uid = st.st_uid;
    spec.gid = st.st_gid;
  }
  const bool ok = write_store_file(path, text, spec, &why);
  wipe_text(&text);
  if (!ok) {
    return refuse(why + ": " + path + " unchanged");
  }
  std::string new_fp;
  {
    KeyRing ring(s);
    new_fp = ring.fingerprint_hex(l);
  }
  std::printf("%s: %s key ID %u -> %u, fingerprint %s -> %s; the other links unchanged\n", path.c_str(), name.c_str(),
              old_id, old_id + 1U, old_fp.c_str(), new_fp.c_str());
  std::printf("  install it on the box (cutbox-keys install) and give the %s node the same key\n", name.c_str());
  print_links(s);
  wipe_store(&s);
  return 0;
}

int cmd_install(const std::string& src, const std::string& dest, bool allow_test) {
  KeyStore s;
  std::string why;
  if (!load(src, &s, &why)) {
    return fail(why + " (install copies only an owner-only store)");
  }
  const auto refuse = [&](const std::string& what) {
    wipe_store(&s);
    return fail(what);
  };
  const std::string test = test_keys_of(s);
  if (!test.empty() && !allow_test) {
    return refuse(src + " holds the public TEST keys (" + test +
                  "): anyone can forge frames with them; not installed (--allow-test-keys for an emulator only)");
  }
  const std::string dir = dir_of(dest);
  if (!make_dirs(dir, &why)) {
    return refuse(why);
  }
  WriteSpec spec;
  spec.replace = true;
  const bool root = ::geteuid() == 0;
  if (root) {
    spec.chown = true;
  }
  std::string text = cutbox::format_key_store(s);
  const bool ok = write_store_file(dest, text, spec, &why);
  wipe_text(&text);
  if (!ok) {
    return refuse(why);
  }
  struct stat st {};
  const bool dir_open = ::stat(dir.c_str(), &st) == 0 && (st.st_mode & (S_IWGRP | S_IWOTH)) != 0;
  std::printf("%s -> %s (mode 0600, owner %s)\n", src.c_str(), dest.c_str(),
              root ? "root" : ("uid " + std::to_string(::geteuid()) + ", not root").c_str());
  print_links(s);
  char* abs = ::realpath(dest.c_str(), nullptr);
  std::printf("  the unit reads it through LoadCredential=cutbox.keys:%s; restart the daemon to use it\n",
              abs != nullptr ? abs : dest.c_str());
  std::free(abs);
  wipe_store(&s);
  if (dir_open) {
    std::fflush(stdout);
    std::fprintf(stderr, "%s: warning: %s is writable by others (mode %s): they can replace the keys\n", kProg,
                 dir.c_str(), mode_text(st.st_mode).c_str());
  }
  if (!test.empty()) {
    std::fflush(stdout);
    std::fprintf(stderr,
                 "%s: warning: installed the public TEST keys (%s): the daemon accepts them only with "
                 "--emulator\n",
                 kProg, test.c_str());
  }
  return 0;
}

int cmd_test_store(const std::string& out_path, bool force) {
  std::string text =
      "# The public TEST keys of cutbox (drivers/key_store.cc, test_key_store()): NOT SECRET, known to anyone.\n"
      "# For the emulator, the vcan harness and the tests only; the daemon refuses them without --emulator.\n"
      "# Written by 'cutbox-keys test-store'; config/test.keys is this file. Its mode does not matter:\n"
      "# the loaders accept this store, and only this one, whatever its mode (load_key_store_test_exempt()).\n" +
      without_leading_comments(cutbox::format_key_store(cutbox::test_key_store()));
  WriteSpec spec;
  spec.replace = force;
  std::string why;
  if (!write_store_file(out_path, text, spec, &why)) {
    return fail(why);
  }
  std::printf("%s: the public TEST keys (not secret: emulator, vcan harness and tests only)\n", out_path.c_str());
  print_links(cutbox::test_key_store());
  return 0;
}

// ---- command line

struct Args {
  std::string cmd;
  std::vector<std::string> pos;
  std::string out, links, link, dest;
  bool have_out = false, have_links = false, have_link = false, have_dest = false;
  bool force = false, allow_test = false;
};

// -1: parsed; else the exit code.
int parse(int argc, char** argv, Args* a) {
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--help" || s == "-h") {
      std::printf("%s", kUsage);
      return 0;
    }
  }
  if (argc < 2) {
    return usage_error("missing command");
  }
  a->cmd = argv[1];
  for (int i = 2; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.size() < 2 || arg[0] != '-') {
      a->pos.push_back(arg);
      continue;
    }
    std::string name = arg;
    std::string value;
    bool has_value = false;
    const std::size_t eq = arg.find('=');
    if (arg.rfind("--", 0) == 0 && eq != std::string::npos) {
      name = arg.substr(0, eq);
      value = arg.substr(eq + 1);
      has_value = true;
    }
    if (name == "--force" || name == "--allow-test-keys") {
      if (has_value) {
        return usage_error(name + " takes no value");
      }
      (name == "--force" ? a->force : a->allow_test) = true;
      continue;
    }
    std::string* target = nullptr;
    bool* have = nullptr;
    if (name == "--out") {
      target = &a->out;
      have = &a->have_out;
    } else if (name == "--links") {
      target = &a->links;
      have = &a->have_links;
    } else if (name == "--link") {
      target = &a->link;
      have = &a->have_link;
    } else if (name == "--dest") {
      target = &a->dest;
      have = &a->have_dest;
    } else {
      return usage_error("unknown option '" + arg + "'");
    }
    if (*have) {
      return usage_error(name + " given twice");
    }
    if (!has_value) {
      if (i + 1 >= argc) {
        return usage_error(name + " needs a value");
      }
      value = argv[++i];
    }
    if (value.empty()) {
      return usage_error(name + " needs a value");
    }
    *target = value;
    *have = true;
  }
  return -1;
}

// "" when the command got exactly what it takes, else what is wrong.
std::string expect(const Args& a, std::size_t n_pos, const std::vector<std::string>& takes) {
  if (a.pos.size() < n_pos) {
    return a.cmd + ": missing argument";
  }
  if (a.pos.size() > n_pos) {
    return a.cmd + ": unexpected argument '" + a.pos[n_pos] + "'";
  }
  const std::pair<const char*, bool> given[] = {{"--out", a.have_out},   {"--links", a.have_links},
                                                {"--link", a.have_link}, {"--dest", a.have_dest},
                                                {"--force", a.force},    {"--allow-test-keys", a.allow_test}};
  for (const auto& [name, on] : given) {
    bool taken = false;
    for (const std::string& t : takes) {
      taken = taken || t == name;
    }
    if (on && !taken) {
      return a.cmd + " takes no " + name;
    }
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  const int rc = parse(argc, argv, &a);
  if (rc >= 0) {
    return rc;
  }
  std::string bad;
  Link link{};
  const auto need_link = [&]() -> std::string {
    if (!a.have_link) {
      return a.cmd + ": needs --link master|slave|console";
    }
    if (!cutbox::parse_link(a.link, &link)) {
      return "--link: unknown link '" + a.link + "' (master, slave or console)";
    }
    return "";
  };
  if (a.cmd == "generate") {
    bad = expect(a, 0, {"--out", "--links", "--force"});
    if (bad.empty() && !a.have_out) {
      bad = "generate: needs --out PATH";
    }
    std::vector<Link> links;
    if (bad.empty()) {
      if (a.have_links) {
        parse_links(a.links, &links, &bad);
      } else {
        links = {Link::kMaster, Link::kSlave, Link::kConsole};
      }
    }
    return bad.empty() ? cmd_generate(a.out, links, a.force) : usage_error(bad);
  }
  if (a.cmd == "test-store") {
    bad = expect(a, 0, {"--out", "--force"});
    if (bad.empty() && !a.have_out) {
      bad = "test-store: needs --out PATH";
    }
    return bad.empty() ? cmd_test_store(a.out, a.force) : usage_error(bad);
  }
  if (a.cmd == "show") {
    bad = expect(a, 1, {});
    return bad.empty() ? cmd_show(a.pos[0]) : usage_error(bad);
  }
  if (a.cmd == "rotate" || a.cmd == "fingerprint") {
    bad = expect(a, 1, {"--link"});
    if (bad.empty()) {
      bad = need_link();
    }
    if (!bad.empty()) {
      return usage_error(bad);
    }
    return a.cmd == "rotate" ? cmd_rotate(a.pos[0], link) : cmd_fingerprint(a.pos[0], link);
  }
  if (a.cmd == "install") {
    bad = expect(a, 1, {"--dest", "--allow-test-keys"});
    return bad.empty() ? cmd_install(a.pos[0], a.have_dest ? a.dest : kDefaultDest, a.allow_test) : usage_error(bad);
  }
  return usage_error("unknown command '" + a.cmd + "'");
}
