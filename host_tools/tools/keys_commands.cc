// The commands of cutbox-keys (generate, show, rotate, install, test-store,
// fingerprint); see cutbox_keys.cc for the contract.
#include "keys_tool.h"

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

namespace cutbox::keys_tool {

using cutbox::KeyRing;
using cutbox::KeyStore;
using cutbox::auth::Link;

namespace {

constexpr std::uint8_t kMaxKeyId = 255;

int fail(const std::string& what) {
  std::fprintf(stderr, "%s: %s\n", kProg, what.c_str());
  return 1;
}

void wipe_store(KeyStore* s) noexcept { cutbox::auth::wipe(s, sizeof *s); }
void wipe_text(std::string* t) noexcept {
  cutbox::auth::wipe(t->data(), t->size());
  t->clear();
}

}  // namespace

namespace {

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

}  // namespace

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

}  // namespace cutbox::keys_tool
