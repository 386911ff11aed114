// The files of cutbox-keys: keys from the OS random source, a store written
// atomically with its mode, the install directories; helpers of cutbox_keys.cc.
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
namespace {

std::string base_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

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

}  // namespace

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

std::string dir_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  if (slash == std::string::npos) {
    return ".";
  }
  return slash == 0 ? "/" : path.substr(0, slash);
}

std::string mode_text(mode_t m) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", static_cast<unsigned>(m & 07777U));
  return buf;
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

bool parse_links(const std::string& list, std::vector<auth::Link>* out, std::string* why) {
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t comma = list.find(',', start);
    const std::string name = list.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    auth::Link l{};
    if (!cutbox::parse_link(name, &l)) {
      *why = "--links: unknown link '" + name + "' (master, slave, console, separated by commas)";
      return false;
    }
    for (const auth::Link seen : *out) {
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

}  // namespace cutbox::keys_tool
