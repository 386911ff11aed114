// The frames of the typed encoders of node_codec.h (what Box, the nodes and the
// console send), for cutbox-frames; and its writer.
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "frames_tool.h"

namespace cutbox::frames_tool {

nlohmann::ordered_json number(double v) {
  if (std::isnan(v)) return nullptr;
  if (v == std::floor(v) && std::fabs(v) < 0x1.0p53) return static_cast<std::int64_t>(v);
  return v;
}

void Json::field_vec(const char* k, const Vec4& v) {
  if (obj_ == nullptr) return;
  nlohmann::ordered_json a = nlohmann::ordered_json::array();
  for (int i = 0; i < 4; ++i) a.push_back(number(v(i)));
  (*obj_)[k] = std::move(a);
}

void Writer::begin(const proto::CanFrame& f, const proto::MessageDef& def, int page, const char* kind) {
  std::printf("(%010zu.%06zu) %s %03X##%X", 1 + index_ / 1000, (index_ % 1000) * 1000, iface_.c_str(),
              static_cast<unsigned>(f.id), f.brs ? 1U : 0U);
  for (std::size_t b = 0; b < f.len; ++b) {
    std::printf("%02X", static_cast<unsigned>(f.data[b]));
  }
  std::printf("\n");
  if (file_ != nullptr) {
    record_ = nlohmann::ordered_json::object();
    record_["index"] = index_;
    record_["id"] = def.id;
    record_["name"] = def.name;
    record_["len"] = def.len;
    record_["page"] = page >= 0 ? nlohmann::ordered_json(page) : nlohmann::ordered_json(nullptr);
    kind_ = kind;
    record_[kind_] = nlohmann::ordered_json::object();
  }
  ++index_;
}

void Writer::end() {
  if (file_ == nullptr) return;
  const std::string text = record_.dump();
  std::fprintf(file_, "%s%s", index_ == 1 ? "" : ",\n", text.c_str());
}

namespace {

template <typename E>
E any_enum(std::mt19937_64& rng, E last) {
  return static_cast<E>(below(rng, static_cast<std::uint64_t>(last) + 1U));
}

Vec4 any_vec(std::mt19937_64& rng, double lin, double ang) {
  return Vec4(uniform(rng, -lin, lin), uniform(rng, -lin, lin), uniform(rng, -lin, lin), uniform(rng, -ang, ang));
}

void status_frame(Writer& w, std::uint8_t page, std::mt19937_64& rng) {
  proto::StatusView v;
  v.page = page;
  v.state = any_enum(rng, State::kFault);
  v.mode = any_enum(rng, Mode::kC);
  v.phase = any_enum(rng, EngagePhase::kClutchWait);
  v.fault = any_enum(rng, FaultCode::kSlaveAuth);
  v.cycle = static_cast<std::uint32_t>(rng());
  // Every field is set whatever the page: the other page's must not travel.
  v.event = any_enum(rng, kEventLast);
  v.fault_sub = static_cast<std::uint16_t>(rng());
  v.absent_mask = static_cast<std::uint8_t>(below(rng, 4));
  v.limit_flags = static_cast<std::uint16_t>(rng());
  v.fault_cycle = static_cast<std::uint32_t>(rng());
  v.missed_deadlines = static_cast<std::uint32_t>(rng());
  v.master_age_s = static_cast<double>(below(rng, 65536)) * 1e-6;
  v.slave_age_s = static_cast<double>(below(rng, 65536)) * 1e-6;
  v.e2e_bad_total = static_cast<std::uint32_t>(rng());
  v.mode_change_ignored = static_cast<std::uint16_t>(rng());
  v.rx_unknown = static_cast<std::uint16_t>(rng());
  v.tx_failed = static_cast<std::uint16_t>(rng());
  v.master_age_cycles = static_cast<std::uint8_t>(rng());
  v.slave_age_cycles = static_cast<std::uint8_t>(rng());
  v.master_enabled = (rng() & 1U) != 0;
  v.slave_enabled = (rng() & 1U) != 0;
  v.chain_closed = (rng() & 1U) != 0;
  v.master_limited = (rng() & 1U) != 0;
  v.slave_limited = (rng() & 1U) != 0;
  v.foreign_sender = (rng() & 1U) != 0;
  v.master_echo_fresh = (rng() & 1U) != 0;
  v.slave_echo_fresh = (rng() & 1U) != 0;
  v.rx_dropped = static_cast<std::uint16_t>(rng());
  v.foreign_id = static_cast<std::uint16_t>(below(rng, 0x800));
  v.rx_wrong_bus = static_cast<std::uint16_t>(rng());
  v.blocked_by = any_enum(rng, kEventLast);
  for (std::uint16_t& s : v.console_seq) {
    s = static_cast<std::uint16_t>(rng());
  }
  v.console_seq_valid = static_cast<std::uint8_t>(below(rng, 16));
  v.profile = static_cast<std::uint8_t>(rng());
  v.session = rng();
  v.master_key_id = static_cast<std::uint8_t>(rng());
  v.slave_key_id = static_cast<std::uint8_t>(rng());
  v.console_key_id = static_cast<std::uint8_t>(rng());
  v.auth_bad_master = static_cast<std::uint16_t>(rng());
  v.auth_bad_slave = static_cast<std::uint16_t>(rng());
  v.auth_bad_console = static_cast<std::uint16_t>(rng());
  v.not_keyed = static_cast<std::uint16_t>(rng());
  v.tare_bias = any_vec(rng, 30.0, 3.0);
  proto::CanFrame f;
  proto::encode_status(v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(proto::Msg::kBoxStatus), page, "typed");
  Json j = w.json();
  j.field_int("page", v.page);
  j.field_int("state", static_cast<std::uint64_t>(v.state));
  j.field_int("mode", static_cast<std::uint64_t>(v.mode));
  j.field_int("phase", static_cast<std::uint64_t>(v.phase));
  j.field_int("fault", static_cast<std::uint64_t>(v.fault));
  j.field_int("cycle", v.cycle);
  if (page == 0) {
    j.field_int("event", static_cast<std::uint64_t>(v.event));
    j.field_int("fault_sub", v.fault_sub);
    j.field_int("absent_mask", v.absent_mask);
    j.field_int("limit_flags", v.limit_flags);
    j.field_int("fault_cycle", v.fault_cycle);
    j.field_int("missed_deadlines", v.missed_deadlines);
    j.field("master_age_s", v.master_age_s);
    j.field("slave_age_s", v.slave_age_s);
    j.field_int("e2e_bad_total", v.e2e_bad_total);
    j.field_int("mode_change_ignored", v.mode_change_ignored);
    j.field_int("rx_unknown", v.rx_unknown);
    j.field_int("tx_failed", v.tx_failed);
    j.field_int("master_age_cycles", v.master_age_cycles);
    j.field_int("slave_age_cycles", v.slave_age_cycles);
    j.field_bool("master_enabled", v.master_enabled);
    j.field_bool("slave_enabled", v.slave_enabled);
    j.field_bool("chain_closed", v.chain_closed);
    j.field_bool("master_limited", v.master_limited);
    j.field_bool("slave_limited", v.slave_limited);
    j.field_bool("foreign_sender", v.foreign_sender);
    j.field_bool("master_echo_fresh", v.master_echo_fresh);
    j.field_bool("slave_echo_fresh", v.slave_echo_fresh);
    j.field_int("rx_dropped", v.rx_dropped);
    j.field_int("foreign_id", v.foreign_id);
    j.field_int("rx_wrong_bus", v.rx_wrong_bus);
    j.field_int("blocked_by", static_cast<std::uint64_t>(v.blocked_by));
  } else {
    j.field_ints("console_seq", v.console_seq.data(), v.console_seq.size());
    j.field_int("console_seq_valid", v.console_seq_valid);
    j.field_int("profile", v.profile);
    j.field_int("session", v.session);
    j.field_int("master_key_id", v.master_key_id);
    j.field_int("slave_key_id", v.slave_key_id);
    j.field_int("console_key_id", v.console_key_id);
    j.field_int("auth_bad_master", v.auth_bad_master);
    j.field_int("auth_bad_slave", v.auth_bad_slave);
    j.field_int("auth_bad_console", v.auth_bad_console);
    j.field_int("not_keyed", v.not_keyed);
    j.field_vec("tare_bias", v.tare_bias);
  }
  w.end();
}

void trace_frame(Writer& w, std::uint8_t sel, std::mt19937_64& rng) {
  proto::TraceView v;
  v.cycle = static_cast<std::uint32_t>(rng());
  v.trace.p_sd = any_vec(rng, 0.3, 3.0);
  v.trace.tau_c = any_vec(rng, 40.0, 4.0);  // tau_c(2) is set but not carried
  v.trace.d_tot = uniform(rng, 0.0, 0.5);
  v.trace.pivot = uniform(rng, -3.0, 3.0);
  v.ramp = static_cast<double>(below(rng, 256)) * 0.004;
  v.master_cmd = any_vec(rng, 40.0, 4.0);
  v.tare_sel = sel;
  v.tare_bias = any_vec(rng, 30.0, 3.0);
  proto::CanFrame f;
  proto::encode_trace(v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(proto::Msg::kBoxTrace), sel, "typed");
  Json j = w.json();
  j.field_int("cycle", v.cycle);
  j.field_vec("p_sd", v.trace.p_sd);
  j.field_vec("tau_c", v.trace.tau_c);
  j.field("d_tot", v.trace.d_tot);
  j.field("pivot", v.trace.pivot);
  j.field("ramp", v.ramp);
  j.field_vec("master_cmd", v.master_cmd);
  j.field_int("tare_sel", v.tare_sel);
  j.field_vec("tare_bias", v.tare_bias);
  w.end();
}

void operator_frame(Writer& w, std::mt19937_64& rng) {
  proto::OperatorView v;
  v.request = any_enum(rng, RequestKind::kProfile);
  v.mode = any_enum(rng, Mode::kC);
  v.console = static_cast<std::uint8_t>(below(rng, kConsoleCount));
  v.arg = static_cast<std::uint8_t>(rng());
  v.seq = static_cast<std::uint16_t>(rng());
  v.session = rng();
  proto::CanFrame f;
  proto::encode_operator(v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(proto::Msg::kOperatorCmd), -1, "typed");
  Json j = w.json();
  j.field_int("request", static_cast<std::uint64_t>(v.request));
  j.field_int("mode", static_cast<std::uint64_t>(v.mode));
  j.field_int("console", v.console);
  j.field_int("arg", v.arg);
  j.field_int("seq", v.seq);
  j.field_int("session", v.session);
  w.end();
}

void state_frame(Writer& w, proto::Msg m, std::mt19937_64& rng) {
  const bool slave = m == proto::Msg::kSlaveState;
  proto::StateView v;
  DeviceState& d = v.state;
  d.deadman = (rng() & 1U) != 0;
  d.node_fault = (rng() & 1U) != 0;
  d.buttons = static_cast<std::uint8_t>(rng());
  d.node_fault_code = static_cast<std::uint8_t>(rng());
  d.pose = any_vec(rng, 0.5, 3.1);
  // The slave's int24 velocities reach +-8.388607 m/s and +-16.777214 rad/s.
  d.vel = slave ? any_vec(rng, 8.0, 16.0) : any_vec(rng, 50.0, 50.0);
  d.wrench = slave ? any_vec(rng, 100.0, 10.0) : Vec4::Zero();
  d.chain_closed = slave ? (rng() & 1U) != 0 : true;
  v.enabled = (rng() & 1U) != 0;
  v.limited = (rng() & 1U) != 0;
  v.echo_cycle = static_cast<std::uint32_t>(rng());
  proto::CanFrame f;
  proto::encode_state(m, v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(m), -1, "typed");
  Json j = w.json();
  j.field_bool("deadman", d.deadman);
  j.field_bool("node_fault", d.node_fault);
  j.field_bool("enabled", v.enabled);
  j.field_bool("limited", v.limited);
  j.field_int("buttons", d.buttons);
  j.field_int("node_fault_code", d.node_fault_code);
  j.field_int("echo_cycle", v.echo_cycle);
  j.field_vec("pose", d.pose);
  j.field_vec("vel", d.vel);
  if (slave) {
    j.field_vec("wrench", d.wrench);
    j.field_bool("chain_closed", d.chain_closed);
  }
  w.end();
}

}  // namespace

void typed_frames(Writer& w, std::size_t n, std::mt19937_64& rng) {
  for (std::uint8_t page = 0; page < 2; ++page) {
    for (std::size_t k = 0; k < n; ++k) status_frame(w, page, rng);
  }
  for (std::uint8_t sel = 0; sel < 4; ++sel) {
    for (std::size_t k = 0; k < n; ++k) trace_frame(w, sel, rng);
  }
  for (std::size_t k = 0; k < n; ++k) operator_frame(w, rng);
  for (const proto::Msg m : {proto::Msg::kMasterState, proto::Msg::kSlaveState}) {
    for (std::size_t k = 0; k < n; ++k) state_frame(w, m, rng);
  }
}

}  // namespace cutbox::frames_tool
