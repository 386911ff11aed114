#include "daemon_start.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <tuple>
#include <vector>

#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "file_bytes.h"
#include "link_kind.h"
#include "loopback_port.h"
#include "os_error.h"
#include "param_store.h"
#include "socketcan_port.h"

namespace cutbox::daemon {
namespace {

// The credential's name in $CREDENTIALS_DIRECTORY (config/cutbox.service, LoadCredential=).
constexpr const char* kCredentialName = "cutbox.keys";

// The links whose key in s is its public TEST key ("master, slave"), or "".
std::string test_key_links(const cutbox::KeyStore& s) {
  const cutbox::KeyStore t = cutbox::test_key_store();
  std::string names;
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    if (s.links[i].present && s.links[i].key == t.links[i].key) {
      names += std::string(names.empty() ? "" : ", ") + cutbox::link_name(static_cast<cutbox::auth::Link>(i));
    }
  }
  return names;
}

}  // namespace

// --keys FILE, else $CREDENTIALS_DIRECTORY/cutbox.keys, else (--emulator only)
// the TEST keys. Returns -1 with *keys filled, else the exit code (the reason
// printed: the loader's message names the file and the line, never a key).
int load_link_keys(const Options& o, LinkKeys* keys) {
  cutbox::KeyStore store;
  std::string path;
  if (!o.keys_path.empty()) {
    path = o.keys_path;
    keys->source = "--keys " + path;
  } else if (const char* dir = std::getenv("CREDENTIALS_DIRECTORY"); dir != nullptr && *dir != '\0') {
    path = std::string(dir) + "/" + kCredentialName;
    keys->source = std::string("$CREDENTIALS_DIRECTORY/") + kCredentialName + " (" + path + ")";
  }
  if (path.empty()) {
    if (!o.emulator) {
      std::fprintf(stderr,
                   "cutbox: no link keys: give --keys FILE, or start from the unit (LoadCredential=%s:"
                   "/etc/cutbox/cutbox.keys sets $CREDENTIALS_DIRECTORY); 'cutbox-keys generate' and 'cutbox-keys "
                   "install' make them; not starting (exit %d; only --emulator runs on the public TEST keys)\n",
                   kCredentialName, kExitNoKeys);
      return kExitNoKeys;
    }
    store = cutbox::test_key_store();
    keys->source = "the public TEST keys (--emulator without --keys)";
    std::fprintf(stderr,
                 "cutbox: warning: --emulator without --keys or $CREDENTIALS_DIRECTORY: running on the public TEST "
                 "keys (test_key_store(), config/test.keys): anyone can forge frames with them; never on a cell\n");
  } else {
    std::string err;
    if (!cutbox::load_key_store_test_exempt(path, &store, &err)) {
      std::fprintf(stderr, "cutbox: link keys: %s; not starting\n", err.c_str());
      return 1;
    }
    const std::string test = test_key_links(store);
    if (!test.empty() && !o.emulator) {
      cutbox::auth::wipe(&store, sizeof store);
      std::fprintf(stderr,
                   "cutbox: link keys %s: the public TEST keys (%s) are refused without --emulator (anyone can forge "
                   "frames with them); install keys made by 'cutbox-keys generate'; not starting (exit %d)\n",
                   path.c_str(), test.c_str(), kExitNoKeys);
      return kExitNoKeys;
    }
    if (!test.empty()) {
      std::fprintf(stderr,
                   "cutbox: warning: link keys %s: the public TEST keys (%s): anyone can forge frames with them "
                   "(--emulator only)\n",
                   path.c_str(), test.c_str());
    }
  }
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    if (!store.links[i].present) {
      std::fprintf(stderr,
                   "cutbox: warning: link keys (%s): no key for the %s link: its frames cannot be verified, the box "
                   "never engages\n",
                   keys->source.c_str(), cutbox::link_name(static_cast<cutbox::auth::Link>(i)));
    }
  }
  keys->ring = std::make_unique<cutbox::KeyRing>(store);
  cutbox::auth::wipe(&store, sizeof store);
  return -1;
}

// "master key ID 1 fingerprint 0123456789abcdef, slave ..., console (no key)".
std::string describe_keys(cutbox::KeyRing& ring) {
  std::string s;
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    const auto l = static_cast<cutbox::auth::Link>(i);
    s += std::string(s.empty() ? "" : ", ") + cutbox::link_name(l);
    s += ring.has(l) ? " key ID " + std::to_string(ring.key_id(l)) + " fingerprint " + ring.fingerprint_hex(l)
                     : std::string(" (no key)");
  }
  return s;
}

std::unique_ptr<cutbox::Port> make_port(const Options& o, const std::string& ifname, std::uint8_t bus, bool receives) {
  if (o.null_port) {
    return std::make_unique<cutbox::LoopbackPort>(ifname, bus);
  }
  cutbox::SocketCanConfig cfg;
  cfg.ifname = ifname;
  cfg.bus_index = bus;
  if (receives) {
    // Every ID of the protocol table: the box judges where each may come from
    // (a state on the wrong bus, a request off the console bus) and notices a
    // second sender of its own IDs (CONTROL_SPEC 7 "Bus"). Unknown IDs stay out.
    static_assert(cutbox::proto::kMessageCount <= std::tuple_size<decltype(cfg.rx_ids)>::value,
                  "a filter for every ID of the protocol table");
    for (const cutbox::proto::MessageDef& m : cutbox::proto::messages()) {
      if (cfg.rx_id_count < cfg.rx_ids.size()) {
        cfg.rx_ids[cfg.rx_id_count++] = m.id;
      }
    }
  }
  cfg.error_frames = receives;
  return std::make_unique<cutbox::SocketCanPort>(cfg);
}

namespace {

// The interfaces the daemon opens, each once (a shared bus names one twice).
std::vector<std::string> distinct_links(const Options& o) {
  std::vector<std::string> out;
  for (const std::string* name : {&o.master_if, &o.slave_if, &o.trace_if, &o.console_if}) {
    if (!name->empty() && std::find(out.begin(), out.end(), *name) == out.end()) {
      out.push_back(*name);
    }
  }
  return out;
}

void note_link(std::string* links_note, const std::string& ifname, const cutbox::LinkInfo& info) {
  *links_note += (links_note->empty() ? "" : ", ") + ifname + " " + (info.kind.empty() ? "(no kind)" : info.kind);
  if (info.kind == "can") {
    *links_note += " " + std::to_string(info.bitrate) + "/" + std::to_string(info.data_bitrate) + " bit/s";
  }
}

}  // namespace

int check_emulator_links(const Options& o, std::string* links_note) {
  std::vector<cutbox::LinkKind> links;
  for (const std::string& name : distinct_links(o)) {
    cutbox::LinkInfo info;
    std::string err;
    if (!cutbox::read_link_info(name, &info, &err)) {
      std::fprintf(stderr, "cutbox: %s (--emulator checks the link kind of every interface)\n", err.c_str());
      return 1;
    }
    note_link(links_note, name, info);
    links.push_back(cutbox::LinkKind{name, info.kind});
  }
  const std::string refusal = cutbox::emulator_link_refusal(links);
  if (!refusal.empty()) {
    std::fprintf(stderr, "cutbox: %s; not starting\n", refusal.c_str());
    return 1;
  }
  return -1;
}

int check_cell_links(const Options& o, std::uint32_t arb_bps, std::uint32_t data_bps, std::string* links_note) {
  for (const std::string& name : distinct_links(o)) {
    cutbox::LinkInfo info;
    std::string err;
    if (!cutbox::read_link_info(name, &info, &err)) {
      std::fprintf(stderr, "cutbox: %s (the daemon checks every interface's bit timing against the image)\n",
                   err.c_str());
      return 1;
    }
    const std::string refusal = cutbox::bit_timing_refusal(name, info, arb_bps, data_bps);
    if (!refusal.empty()) {
      std::fprintf(stderr, "cutbox: %s; not starting\n", refusal.c_str());
      return 1;
    }
    note_link(links_note, name, info);
  }
  return -1;
}

int open_ports(const Options& o, bool shared_bus, bool trace_own_iface, bool console_own, OpenPorts* out) {
  out->master = make_port(o, o.master_if, kBusMaster, true);
  if (!shared_bus) {
    out->slave = make_port(o, o.slave_if, kBusSlave, true);
  }
  Port* slave_port = shared_bus ? out->master.get() : out->slave.get();
  Port* trace_port = nullptr;
  if (trace_own_iface) {
    if (o.trace_if == o.slave_if) {
      trace_port = slave_port;
    } else {
      out->trace = make_port(o, o.trace_if, kBusTrace, false);
      trace_port = out->trace.get();
    }
  }
  if (console_own) {
    out->console = make_port(o, o.console_if, kBusConsole, true);
  }
  for (Port* p : {out->master.get(), out->slave.get(), out->trace.get(), out->console.get()}) {
    std::string err;
    if (p != nullptr && !p->open(&err)) {
      std::fprintf(stderr, "cutbox: %s\n", err.c_str());
      return 1;
    }
  }
  out->ports.master = out->master.get();
  out->ports.slave = slave_port;
  out->ports.trace = trace_port;
  out->ports.console = out->console.get();
  return -1;
}

Loaded load_parameters(const Options& o) {
  Loaded l;
  if (!o.image_path.empty()) {
    // An image file, read once and decoded as the store's active slot is; what
    // does not load is a PARAM_INVALID loader sub-code, as with a store.
    std::vector<std::uint8_t> bytes;
    std::string error;
    std::uint32_t sequence = 0;
    if (!read_file_bytes(o.image_path, kStoreSlotSize, &bytes, &error)) {
      l.load_error = sub::kParamImageMissing;
      l.note = "image " + o.image_path + ": " + error;
    } else {
      l.load_error = decode_param_image(bytes.data(), bytes.size(), &l.params, &sequence);
      l.note = "image " + o.image_path +
               (l.load_error == 0 ? ": " + std::to_string(bytes.size()) + " bytes, sequence " + std::to_string(sequence)
                                  : ": " + std::string(describe_param_subcode(l.load_error).c_str()));
      if (l.load_error != 0) {
        l.params = default_params();
      }
    }
    l.warn_about = "parameter image " + o.image_path;
  } else if (!o.store_path.empty()) {
    const BootParams bp = load_boot_params(o.store_path);
    l.params = bp.params;
    l.load_error = bp.load_error;
    l.note = "store " + o.store_path + ": " + bp.message;
    l.warn_about = "parameter store " + o.store_path;
  } else {
    return l;
  }
  const ParamErrors errs = validate(l.params);
  const std::uint16_t why = (l.load_error != 0) ? l.load_error : param_error_subcode(errs);
  if (why != 0) {
    // The box runs and reports FAULT(PARAM_INVALID) on the bus: that is what a
    // console and the nodes must see; it never controls on defaults.
    std::fprintf(stderr, "cutbox: warning: %s: %s: the box stays in FAULT(PARAM_INVALID), sub-code %s\n",
                 l.warn_about.c_str(), describe_param_subcode(why).c_str(), hex4(why).c_str());
  }
  return l;
}

}  // namespace cutbox::daemon
