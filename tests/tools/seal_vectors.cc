// seal_vectors: frames sealed by the C++ side of authentication (the Box, the
// rig's nodes and console: firmware/src/auth.cc through drivers/mac_nettle),
// for tests/tools/v2frames_mac_test.py, which recomputes every MAC and CRC with
// the Python mirror of tests/vcan/v2frames.py (python3-cryptography) and needs
// no CAN. A test helper, not a tool.
//
//   seal_vectors [--keys FILE] [--cycle-origin N]
//
// Runs a keyed Box (tests/unit/box_keys_rig.h; the TEST keys, or --keys FILE)
// for 250 cycles (at 1 kHz: BOX_STATUS pages 0 and 1) from --cycle-origin
// (default 0xFFFFFFF0, so the 64-bit cycle crosses 2^32 and the freshness's
// high word matters), with both nodes keying
// through KEY_HELLO / KEY_SESSION and sealing their states, and one sealed
// ENGAGE of console 2. Prints one JSON object per line per authenticated
// frame, received or sent by the box:
//   {"name": "MASTER_STATE", "data": "<hex>", "key": "long"|"node"|"console",
//    "link": "master"|"slave"|"console", "session": S, "nonce": N, "freshness": F}
// key "long": the link's long-term key; "node": KDF(K_link, link || Session ||
// Nonce); "console": KDF(K_console, link || Session). Never a key byte.
// Exit 0; 1 the store cannot be read; 2 usage.
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "../unit/box_keys_rig.h"
#include "cutbox/auth.h"
#include "cutbox/node_codec.h"
#include "key_store.h"

namespace {

using cutbox::proto::CanFrame;

struct Out {
  std::uint64_t session = 0;
  std::uint64_t nonce[2] = {0, 0};
};

void print(const Out& o, const char* name, const CanFrame& f, const char* key, cutbox::auth::Link l,
           std::uint64_t freshness) {
  std::string hex;
  char b[4];
  for (std::size_t i = 0; i < f.len; ++i) {
    std::snprintf(b, sizeof b, "%02x", static_cast<unsigned>(f.data[i]));
    hex += b;
  }
  const auto li = static_cast<std::size_t>(l);
  std::printf("{\"name\": \"%s\", \"data\": \"%s\", \"key\": \"%s\", \"link\": \"%s\", \"session\": %" PRIu64
              ", \"nonce\": %" PRIu64 ", \"freshness\": %" PRIu64 "}\n",
              name, hex.c_str(), key, cutbox::link_name(l), o.session, li < 2 ? o.nonce[li] : 0U, freshness);
}

const char* message_name(std::uint32_t id) {
  const std::size_t mi = cutbox::proto::message_index(id);
  return mi < cutbox::proto::kMessageCount ? cutbox::proto::messages()[mi].name : "?";
}

}  // namespace

int main(int argc, char** argv) {
  using namespace cutbox;  // NOLINT(google-build-using-namespace): a test helper
  std::string keys_path;
  std::uint64_t origin = 0xFFFFFFF0U;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--keys" || a == "--cycle-origin") && i + 1 < argc) {
      const std::string v = argv[++i];
      if (a == "--keys") {
        keys_path = v;
      } else {
        origin = std::strtoull(v.c_str(), nullptr, 0);
      }
    } else {
      std::fprintf(stderr, "usage: seal_vectors [--keys FILE] [--cycle-origin N]\n");
      return 2;
    }
  }
  KeyStore store = test_key_store();
  std::string err;
  if (!keys_path.empty() && !load_key_store_test_exempt(keys_path, &store, &err)) {
    std::fprintf(stderr, "seal_vectors: %s\n", err.c_str());
    return 1;
  }
  BoxConfig cfg = test::rig_config();
  cfg.cycle_origin = static_cast<std::uint32_t>(origin);
  test::BoxRig rig(default_params(), cfg, store);
  Out o;
  o.session = rig.box.session();
  o.nonce[0] = test::kMasterNonce;
  o.nonce[1] = test::kSlaveNonce;
  std::uint64_t cycle64 = cfg.cycle_origin;
  std::vector<CanFrame> rx;
  for (int k = 0; k < 250; ++k) {
    rx.clear();
    test::Nodes& n = rig.nodes;
    if (!rig.hellos_sent) {
      // What step() adds on the first cycle, printed here: sealed under the long-term keys.
      CanFrame h = n.master_link.end().hello(0);
      print(o, "KEY_HELLO_MASTER", h, "long", auth::Link::kMaster, test::kMasterNonce);
      h = n.slave_link.end().hello(0);
      print(o, "KEY_HELLO_SLAVE", h, "long", auth::Link::kSlave, test::kSlaveNonce);
    }
    for (test::NodeLink* l : {&n.master_link, &n.slave_link}) {
      if (!l->keyed()) {
        continue;
      }
      CanFrame f = l == &n.master_link ? n.master_frame() : n.slave_frame();
      proto::StateView v;
      (void)proto::decode_state(f, l->state_msg(), &v);
      print(o, message_name(f.id), f, "node", l->link(), l->freshness(v.echo_cycle));
      rx.push_back(f);
    }
    if (k == 20) {
      CanFrame f = n.op_frame(RequestKind::kEngage, Mode::kT, 2);
      proto::OperatorView ov;
      (void)proto::decode_operator(f, &ov);
      print(o, "OPERATOR_CMD", f, "console", auth::Link::kConsole, auth::operator_freshness(ov.console, ov.seq));
      rx.push_back(f);
    }
    const Box::TxBatch& tx = rig.step(rx);
    cycle64 = auth::rebuild_freshness(cycle64, rig.box.outputs().status.cycle);
    for (std::size_t i = 0; i < tx.count; ++i) {
      const CanFrame& f = tx.frames[i];
      switch (f.id) {
        case proto::kIdMasterCmd:
          print(o, "MASTER_CMD", f, "node", auth::Link::kMaster, cycle64);
          break;
        case proto::kIdSlaveCmd:
          print(o, "SLAVE_CMD", f, "node", auth::Link::kSlave, cycle64);
          break;
        case proto::kIdBoxStatus:
          print(o, "BOX_STATUS", f, "console", auth::Link::kConsole, cycle64);
          break;
        case proto::kIdKeySession: {
          proto::KeySessionView ks;
          (void)proto::decode_key_session(f, &ks);
          print(o, "KEY_SESSION", f, "long", static_cast<auth::Link>(ks.link), ks.nonce);
          break;
        }
        default:
          break;  // BOX_TRACE: not authenticated
      }
    }
  }
  auth::wipe(&store, sizeof store);
  return 0;
}
