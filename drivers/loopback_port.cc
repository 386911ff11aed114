#include "loopback_port.h"

#include <algorithm>
#include <utility>

namespace cutbox {

LoopbackPort::LoopbackPort(std::string name, std::uint8_t bus_index) : name_(std::move(name)), bus_index_(bus_index) {}

bool LoopbackPort::open(std::string* /*error*/) { return true; }

std::size_t LoopbackPort::recv_all(proto::CanFrame* out, std::size_t cap) noexcept {
  std::size_t n = 0;
  while (n < cap && to_box_.pop(&out[n])) {
    out[n].iface = bus_index_;
    ++stats_.rx_frames;
    if (!out[n].fd) {
      ++stats_.rx_classic;
    }
    ++n;
  }
  if (n == cap && to_box_.size() > 0) {
    ++stats_.rx_cap_hits;
  }
  return n;
}

bool LoopbackPort::send(const proto::CanFrame& f) noexcept {
  if (refuse_ > 0) {
    --refuse_;
    ++stats_.tx_full;
    if (tx_failed_since_health_ < 0xFFFFU) {
      ++tx_failed_since_health_;
    }
    return false;
  }
  if (!to_peer_.push(f)) {
    proto::CanFrame oldest;
    to_peer_.pop(&oldest);
    ++dropped_for_peer_;
    to_peer_.push(f);
  }
  ++stats_.tx_frames;
  return true;
}

BusHealth LoopbackPort::health() noexcept {
  BusHealth h;
  h.bus_off = bus_off_;
  h.error_passive = error_passive_;
  h.controller_problem = controller_problem_;
  controller_problem_ = false;
  h.tx_failed = static_cast<std::uint16_t>(std::max<std::uint32_t>(tx_failed_since_health_, reported_tx_failed_));
  tx_failed_since_health_ = 0;
  return h;
}

bool LoopbackPort::peer_send(const proto::CanFrame& f) noexcept { return to_box_.push(f); }

bool LoopbackPort::peer_recv(proto::CanFrame* out) noexcept { return to_peer_.pop(out); }

}  // namespace cutbox
