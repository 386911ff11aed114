#include "key_store.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace cutbox {
namespace {

constexpr const char* kHeader = "cutbox-keys v1";

int hex_digit(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string hex(const std::uint8_t* p, std::size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (std::size_t i = 0; i < n; ++i) {
    s += d[p[i] >> 4U];
    s += d[p[i] & 15U];
  }
  return s;
}

// 16 bytes each, ASCII, so a dump shows what they are.
constexpr char kTestKeys[auth::kLinkCount][auth::kKeyBytes + 1] = {"TEST-KEY-master!", "TEST-KEY-slave!!",
                                                                   "TEST-KEY-console"};

/// One "<link> <key id> <hex>" line of the store (line number n) into s.
bool parse_key_line(const std::string& body, int n, KeyStore& s, std::string* error) {
  std::istringstream f(body);
  std::string name;
  std::string id;
  std::string key;
  std::string extra;
  f >> name >> id >> key >> extra;
  auth::Link l{};
  if (!parse_link(name, &l)) {
    *error = "line " + std::to_string(n) + ": unknown link '" + name + "' (master, slave or console)";
    return false;
  }
  char* end = nullptr;
  const unsigned long kid = std::strtoul(id.c_str(), &end, 10);
  if (id.empty() || *end != '\0' || kid < 1 || kid > 255) {
    *error = "line " + std::to_string(n) + ": key id '" + id + "' of " + name + " is not in 1..255";
    return false;
  }
  if (key.size() != 2 * auth::kKeyBytes) {
    *error = "line " + std::to_string(n) + ": the key of " + name + " must be 32 hex digits (128 bits), not " +
             std::to_string(key.size()) + " characters";
    return false;
  }
  LinkKey& k = s.link(l);
  if (k.present) {
    *error = "line " + std::to_string(n) + ": a second key for " + name;
    return false;
  }
  for (std::size_t i = 0; i < auth::kKeyBytes; ++i) {
    const int hi = hex_digit(key[2 * i]);
    const int lo = hex_digit(key[2 * i + 1]);
    if (hi < 0 || lo < 0) {
      *error = "line " + std::to_string(n) + ": the key of " + name + " has a character that is not hex";
      return false;
    }
    k.key[i] = static_cast<std::uint8_t>((hi << 4) | lo);
  }
  if (!extra.empty()) {
    *error = "line " + std::to_string(n) + ": unexpected text after the key of " + name;
    return false;
  }
  k.present = true;
  k.key_id = static_cast<std::uint8_t>(kid);
  return true;
}

}  // namespace

const char* link_name(auth::Link l) noexcept {
  switch (l) {
    case auth::Link::kMaster:
      return "master";
    case auth::Link::kSlave:
      return "slave";
    case auth::Link::kConsole:
      return "console";
  }
  return "?";
}

bool parse_link(const std::string& name, auth::Link* out) noexcept {
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    const auto l = static_cast<auth::Link>(i);
    if (name == link_name(l)) {
      *out = l;
      return true;
    }
  }
  return false;
}

KeyStore test_key_store() {
  KeyStore s;
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    s.links[i].present = true;
    s.links[i].key_id = 1;
    std::memcpy(s.links[i].key.data(), kTestKeys[i], auth::kKeyBytes);
  }
  return s;
}

bool holds_test_key(const KeyStore& s) noexcept {
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    if (s.links[i].present && std::memcmp(s.links[i].key.data(), kTestKeys[i], auth::kKeyBytes) == 0) {
      return true;
    }
  }
  return false;
}

bool parse_key_store(const std::string& text, KeyStore* out, std::string* error) {
  KeyStore s;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  bool header = false;
  while (std::getline(in, line)) {
    ++n;
    const std::size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') {
      continue;
    }
    const std::string body = line.substr(first);
    if (!header) {
      if (body.rfind(kHeader, 0) != 0) {
        *error = "line " + std::to_string(n) + ": expected the header '" + kHeader + "'";
        return false;
      }
      header = true;
      continue;
    }
    if (!parse_key_line(body, n, s, error)) {
      return false;
    }
  }
  if (!header) {
    *error = std::string("not a key store: no '") + kHeader + "' header";
    return false;
  }
  *out = s;
  return true;
}

std::string format_key_store(const KeyStore& s) {
  std::string out = "# cutbox link keys: secret, root-only (mode 0600 or 0400). Written by cutbox-keys.\n";
  out += kHeader;
  out += "\n";
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    const LinkKey& k = s.links[i];
    if (k.present) {
      out += std::string(link_name(static_cast<auth::Link>(i))) + " " + std::to_string(k.key_id) + " " +
             hex(k.key.data(), k.key.size()) + "\n";
    }
  }
  return out;
}

bool load_key_store(const std::string& path, KeyStore* out, std::string* error, bool check_mode) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    *error = path + ": " + std::strerror(errno);
    return false;
  }
  if (check_mode && (st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(st.st_mode & 07777U));
    *error = path + ": mode " + mode + " lets others read the link keys; allowed: owner only (chmod 600 " + path + ")";
    return false;
  }
  std::ifstream f(path);
  if (!f) {
    *error = path + ": cannot be read";
    return false;
  }
  std::stringstream ss;
  ss << f.rdbuf();
  std::string text = ss.str();
  const bool ok = parse_key_store(text, out, error);
  auth::wipe(text.data(), text.size());
  if (!ok) {
    *error = path + ": " + *error;
  }
  return ok;
}

bool is_test_store(const KeyStore& s) noexcept {
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    const LinkKey& k = s.links[i];
    if (!k.present || k.key_id != 1 || std::memcmp(k.key.data(), kTestKeys[i], auth::kKeyBytes) != 0) {
      return false;
    }
  }
  return true;
}

bool load_key_store_test_exempt(const std::string& path, KeyStore* out, std::string* error) {
  if (load_key_store(path, out, error, true)) {
    return true;
  }
  const std::string strict_error = *error;
  KeyStore s;
  std::string ignored;
  if (load_key_store(path, &s, &ignored, false) && is_test_store(s)) {
    *out = s;
    error->clear();
    return true;
  }
  auth::wipe(&s, sizeof s);
  *error = strict_error;
  return false;
}

KeyRing::KeyRing(const KeyStore& store) {
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    const auto l = static_cast<auth::Link>(i);
    const LinkKey& k = store.links[i];
    present_[i] = k.present;
    key_id_[i] = k.present ? k.key_id : 0;
    if (k.present) {
      mac_.set_key(auth::slot_long_term(l), k.key.data());
    }
  }
}

std::string KeyRing::fingerprint_hex(auth::Link l) {
  if (!has(l)) {
    return "-";
  }
  const auto fp = auth::fingerprint(mac_.provider(), auth::slot_long_term(l));
  return hex(fp.data(), fp.size());
}

void attach_keys(KeyRing& ring, BoxConfig* cfg) noexcept {
  cfg->mac = ring.provider();
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    cfg->key_id[i] = ring.key_id(static_cast<auth::Link>(i));
  }
}

LinkEnd::LinkEnd(auth::Link link, const KeyStore& store, std::uint64_t nonce)
    : link_(link), ring_(store), key_id_(ring_.key_id(link)), nonce_(nonce) {}

void LinkEnd::set_nonce(std::uint64_t nonce) noexcept {
  nonce_ = nonce;
  keyed_ = false;
}

proto::CanFrame LinkEnd::hello(std::uint8_t counter) {
  proto::KeyHelloView h;
  h.link = static_cast<std::uint8_t>(link_);
  h.key_id = key_id_;
  h.nonce = nonce_;
  proto::CanFrame f;
  proto::encode_key_hello(h, counter, &f);
  auth::seal(ring_.provider(), auth::slot_long_term(link_), proto::key_hello_msg(h.link), nonce_, &f);
  return f;
}

bool LinkEnd::adopt(const proto::CanFrame& f) {
  proto::KeySessionView k;
  if (proto::decode_key_session(f, &k) != proto::Integrity::kOk || k.link != static_cast<std::uint8_t>(link_) ||
      k.key_id != key_id_ || k.nonce != nonce_ ||
      !auth::verify(ring_.provider(), auth::slot_long_term(link_), proto::Msg::kKeySession, k.nonce, f)) {
    return false;
  }
  use_session(k.session, k.cycle_hi);
  return true;
}

void LinkEnd::use_session(std::uint64_t session, std::uint16_t cycle_hi) {
  const bool node = link_ != auth::Link::kConsole;
  auth::install_session_key(ring_.provider(), auth::slot_long_term(link_), auth::slot_session(link_), link_, session,
                            nonce_, node);
  session_ = session;
  cycle_hi_ = cycle_hi;
  keyed_ = true;
}

void LinkEnd::seal(proto::Msg m, std::uint64_t freshness, proto::CanFrame* f) {
  if (keyed_) {
    auth::seal(ring_.provider(), auth::slot_session(link_), m, freshness, f);
  }
}

bool LinkEnd::verify(proto::Msg m, std::uint64_t freshness, const proto::CanFrame& f) {
  return keyed_ && auth::verify(ring_.provider(), auth::slot_session(link_), m, freshness, f);
}

BoxConfig with_keys(BoxConfig cfg, KeyRing& ring) noexcept {
  attach_keys(ring, &cfg);
  return cfg;
}

proto::CanFrame sealed_request(LinkEnd& console, const proto::OperatorView& o, std::uint8_t counter) {
  proto::CanFrame f;
  proto::encode_operator(o, counter, &f);
  console.seal(proto::Msg::kOperatorCmd, auth::operator_freshness(o.console, o.seq), &f);
  return f;
}

}  // namespace cutbox
