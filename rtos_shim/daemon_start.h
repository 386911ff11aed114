// The daemon's start-up steps before the loop (cutbox_main.cc tells the order):
// the parameters (an image or a store, read once), the link keys, the
// --emulator check of the link kinds, the ports. Start-up only: allocates, prints.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "box_loop.h"
#include "cutbox/params_generated.h"
#include "daemon_options.h"
#include "key_store.h"
#include "port.h"

namespace cutbox::daemon {

// Exit status of a real-time refusal (documented in docs/daemon.md).
inline constexpr int kExitRealTime = 3;
// Exit status when there are no link keys a cell may use (none given, or the TEST keys).
inline constexpr int kExitNoKeys = 4;

/// The parameters the Box is built from: Box box(params, load_error, ...).
struct Loaded {
  Params params = default_params();
  std::uint16_t load_error = 0;          ///< 0 loaded, else a PARAM_INVALID loader sub-code
  std::string note = "schema defaults";  ///< for the start-up line
  std::string warn_about;                ///< "parameter image F" / "parameter store F"
};

/// --image FILE (decoded once), else --store FILE (load_boot_params()), else the
/// schema defaults. Warns on stderr when the box will stay in FAULT(PARAM_INVALID)
/// for a load error, a range or a rule (the box runs and reports it).
Loaded load_parameters(const Options& o);

/// The link keys of this run: a KeyRing that outlives the Box (built before it).
struct LinkKeys {
  std::unique_ptr<KeyRing> ring;
  std::string source;  ///< where they came from, for the start-up line
};

/// Link keys (DESIGN.md "Security profile", drivers/key_store.h): read
/// once at start, from --keys FILE, else from $CREDENTIALS_DIRECTORY/cutbox.keys
/// when that variable is set (systemd's LoadCredential=cutbox.keys:..., what
/// config/cutbox.service does), else, with --emulator only, the fixed public TEST
/// keys (a warning on stderr names them public). Without any of these the daemon
/// refuses to start (exit 4), and so it does for a store holding a TEST key
/// without --emulator (anyone can forge frames with them). A store that does
/// not load (missing, mode with group or other bits, a bad line) is exit 1 with
/// the loader's message (the line and field, never a key). The TEST store alone
/// is accepted whatever its file mode (its keys are public: config/test.keys is
/// 0644 in a checkout; load_key_store_test_exempt()). The keys go into a KeyRing
/// built before the Box and destroyed after it (BoxConfig::mac = its provider,
/// BoxConfig::key_id from the store); the store's copy is wiped. At start the
/// daemon prints each link's key ID and fingerprint, never a key.
///
/// --keys FILE, else $CREDENTIALS_DIRECTORY/cutbox.keys, else (--emulator only)
/// the TEST keys. Returns -1 with *keys filled, else the exit code (the reason
/// printed: the loader's message names the file and the line, never a key).
int load_link_keys(const Options& o, LinkKeys* keys);

/// "master key ID 1 fingerprint 0123456789abcdef, slave ..., console (no key)".
std::string describe_keys(KeyRing& ring);

/// --emulator: every CAN interface to open must be virtual (the kernel's link
/// kind), checked before any socket is opened. Returns -1 with *links_note
/// ("vcan0 vcan, ...") when they are, else the exit code (printed).
int check_emulator_links(const Options& o, std::string* links_note);

/// Without --emulator: every CAN controller the daemon opens (link kind "can")
/// runs CAN FD at the image's bit rates (link_kind.h bit_timing_refusal()),
/// read from the kernel before any socket is opened. -1 to go on; 1 after
/// printing the refusal naming the link's value and the image's.
int check_cell_links(const Options& o, std::uint32_t arb_bps, std::uint32_t data_bps, std::string* links_note);

/// A LoopbackPort with --null-port, else a SocketCAN FD port on ifname; one that
/// receives gets a filter for every ID of the protocol table.
std::unique_ptr<Port> make_port(const Options& o, const std::string& ifname, std::uint8_t bus, bool receives);

/// The ports of this run, each opened once (one socket for a shared bus, the
/// trace on the slave's when it names that interface), and what the loop uses.
struct OpenPorts {
  std::unique_ptr<Port> master;
  std::unique_ptr<Port> slave;    ///< none on a shared bus
  std::unique_ptr<Port> trace;    ///< only on an interface of its own
  std::unique_ptr<Port> console;  ///< only for bus.console_bus = 2
  BoxPorts ports;
};

/// Makes and opens the ports. Returns -1 when every one opened, else the exit
/// code (the interface and the errno printed).
int open_ports(const Options& o, bool shared_bus, bool trace_own_iface, bool console_own, OpenPorts* out);

}  // namespace cutbox::daemon
