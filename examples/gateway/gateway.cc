// An example gateway on the cutbox node kit: the device contract
// (docs/device_contract.md) on a SocketCAN interface around a device. The
// device here is a toy: a damped 4-DoF mass (x, y, z, yaw) in software, with
// HOLD as a position hold. A gateway for a real device replaces ToyDevice
// with one that reads the device's sensors and commands its actuators
// (docs/bringup.md: a Franka arm, a Virtuose or Force Dimension master); the
// loop below stays as it is.
//
//   cutbox-example-gateway --role master|slave --if IFACE --image FILE.cbp
//                          [--seconds S] [--keys FILE]
//
// --image is the parameter image the box runs (cutbox-param compile): the
// node takes its period, its counter rule and its watchdog from it
// (cutbox::node::node_contract). Without --keys the node uses the public
// TEST key of its link: for a bench on vcan only.
// Exit: 0 stopped (SIGINT, SIGTERM, --seconds), 1 start failure, 2 usage.
#include <time.h>

#include <algorithm>
#include <array>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "cutbox/box.h"
#include "cutbox/node/contract.h"
#include "cutbox/node/gateway.h"
#include "cutbox/param_image.h"
#include "file_bytes.h"
#include "key_store.h"
#include "socketcan_port.h"

namespace {

using cutbox::Vec4;

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_stop(int /*sig*/) { g_stop = 1; }

std::uint64_t now_us() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1000000U + static_cast<std::uint64_t>(ts.tv_nsec) / 1000U;
}

// The toy device: mass m, viscous damping b per axis (yaw: inertia, damping);
// hold() clamps it where it is, as a position-held arm or a master at rest.
class ToyDevice final : public cutbox::node::Device {
 public:
  explicit ToyDevice(bool master) : master_(master) {}

  // The device's own control period (the gateway's loop calls it).
  void step(double dt) noexcept {
    if (holding_) {
      vel_.setZero();
      return;
    }
    const Vec4 mass(kMass, kMass, kMass, kInertia);
    const Vec4 damping(kDamping, kDamping, kDamping, kYawDamping);
    const Vec4 acc = (cmd_ - damping.cwiseProduct(vel_)).cwiseQuotient(mass);
    vel_ += acc * dt;
    pose_ += vel_ * dt;
  }

  cutbox::DeviceState read() noexcept override {
    cutbox::DeviceState s;
    s.pose = pose_;
    s.vel = vel_;
    s.wrench = Vec4::Zero();  // slave: nothing touches the toy's blade
    s.deadman = false;        // master: nobody holds the toy's handle
    return s;
  }
  void apply_wrench(const Vec4& wrench) noexcept override {
    cmd_ = wrench;
    holding_ = false;
  }
  void hold() noexcept override {
    cmd_.setZero();
    holding_ = true;
  }

 private:
  static constexpr double kMass = 2.0;        // kg
  static constexpr double kDamping = 20.0;    // N s/m
  static constexpr double kInertia = 0.02;    // kg m^2
  static constexpr double kYawDamping = 0.2;  // N m s/rad
  bool master_;
  bool holding_ = true;
  Vec4 pose_ = Vec4(0.0, 0.0, 0.05, 0.0);
  Vec4 vel_ = Vec4::Zero();
  Vec4 cmd_ = Vec4::Zero();
};

int usage(const char* why) {
  std::fprintf(stderr,
               "cutbox-example-gateway: %s\n"
               "usage: cutbox-example-gateway --role master|slave --if IFACE --image FILE.cbp [--seconds S] "
               "[--keys FILE]\n",
               why);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string role;
  std::string ifname;
  std::string image;
  std::string keys;
  double seconds = 0.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::printf(
          "usage: cutbox-example-gateway --role master|slave --if IFACE --image FILE.cbp [--seconds S] "
          "[--keys FILE]\n");
      return 0;
    }
    if (i + 1 >= argc) {
      return usage(("missing the value of " + a).c_str());
    }
    const std::string v = argv[++i];
    if (a == "--role") {
      role = v;
    } else if (a == "--if") {
      ifname = v;
    } else if (a == "--image") {
      image = v;
    } else if (a == "--keys") {
      keys = v;
    } else if (a == "--seconds") {
      char* end = nullptr;
      seconds = std::strtod(v.c_str(), &end);
      if (end == v.c_str() || *end != '\0' || !(seconds >= 0.0)) {
        return usage("--seconds wants a number >= 0");
      }
    } else {
      return usage(("unknown option " + a).c_str());
    }
  }
  if (role != "master" && role != "slave") {
    return usage("--role wants master or slave");
  }
  if (ifname.empty() || image.empty()) {
    return usage("--if and --image are required");
  }
  const bool master = role == "master";

  // The parameters the box runs on: the node's period, counter rule, watchdog.
  std::vector<std::uint8_t> bytes;
  std::string err;
  if (!cutbox::read_file_bytes(image, 64U * 1024U, &bytes, &err)) {
    std::fprintf(stderr, "cutbox-example-gateway: %s\n", err.c_str());
    return 1;
  }
  cutbox::Params params;
  const std::uint16_t bad = cutbox::decode_param_image(bytes.data(), bytes.size(), &params, nullptr);
  if (bad != 0) {
    std::fprintf(stderr, "cutbox-example-gateway: %s: not an image of this schema (%s)\n", image.c_str(),
                 cutbox::describe_param_subcode(bad).c_str());
    return 1;
  }
  cutbox::node::NodeConfig cfg = cutbox::node::node_contract(params);
  cfg.plant_step_us = 1000;  // the device's control period: the loop below runs at 1 kHz
  if (!keys.empty()) {
    cutbox::KeyStore store;  // owner-only mode required, as the daemon's
    if (!cutbox::load_key_store(keys, &store, &err)) {
      std::fprintf(stderr, "cutbox-example-gateway: %s\n", err.c_str());
      return 1;
    }
    cfg.key = store.link(master ? cutbox::auth::Link::kMaster : cutbox::auth::Link::kSlave);
    cutbox::auth::wipe(&store, sizeof store);
  } else {
    std::fprintf(stderr, "cutbox-example-gateway: no --keys: the public TEST key (a bench on vcan only)\n");
  }
  cfg.nonce_seed = now_us();  // a real gateway draws it from getrandom(2)

  ToyDevice device(master);
  cutbox::node::Gateway node(master ? cutbox::node::NodeRole::kMaster : cutbox::node::NodeRole::kSlave, cfg, device);

  cutbox::SocketCanConfig pc;
  pc.ifname = ifname;
  pc.bus_index = master ? cutbox::kBusMaster : cutbox::kBusSlave;
  pc.rx_ids = {master ? cutbox::proto::kIdMasterCmd : cutbox::proto::kIdSlaveCmd, cutbox::proto::kIdBoxStatus,
               cutbox::proto::kIdKeySession};
  pc.rx_id_count = 3;
  cutbox::SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-example-gateway: %s\n", err.c_str());
    return 1;
  }
  std::signal(SIGINT, on_stop);
  std::signal(SIGTERM, on_stop);
  std::printf("cutbox-example-gateway: %s node on %s, period %u us, watchdog %u ms\n", role.c_str(), ifname.c_str(),
              cfg.period_us, cfg.watchdog_ms);
  std::fflush(stdout);

  // The device's control loop at 1 kHz: device step, node, bus.
  const std::uint64_t t0 = now_us();
  std::uint64_t last = t0;
  std::array<cutbox::proto::CanFrame, 32> frames{};
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  while (g_stop == 0 && (seconds <= 0.0 || static_cast<double>(now_us() - t0) * 1e-6 < seconds)) {
    const std::uint64_t t = now_us();
    device.step(static_cast<double>(t - last) * 1e-6);
    last = t;
    node.advance_to(t);
    const std::size_t n = port.recv_all(frames.data(), frames.size());
    for (std::size_t i = 0; i < n; ++i) {
      node.on_frame(frames[i], frames[i].timestamp_us != 0 ? std::max(frames[i].timestamp_us, t) : t);
    }
    const std::size_t m = node.take_tx(frames.data(), frames.size());
    for (std::size_t i = 0; i < m; ++i) {
      port.send(frames[i]);
    }
    next.tv_nsec += 1000000;
    if (next.tv_nsec >= 1000000000) {
      next.tv_nsec -= 1000000000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
  }
  const cutbox::node::NodeCounters& c = node.counters();
  std::printf("cutbox-example-gateway: stopped: %u commands, %u answers, %u free-running, %u sessions, %u bad\n",
              c.rx_valid, c.tx_answers, c.tx_free_run, c.sessions_adopted, c.rx_bad);
  return 0;
}
