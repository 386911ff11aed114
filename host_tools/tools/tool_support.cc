#include "tools/tool_support.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iterator>
#include <memory>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "cutbox/auth.h"
#include "cutbox/core.h"
#include "cutbox/envelope.h"
#include "cutbox/param_image.h"
#include "cutbox/protocol.h"
#include "param_store.h"
#include "params/param_source.h"
#include "params/param_text.h"

namespace cutbox::tools {
namespace {

struct Misbehaviour {
  const char* name;
  bool sim::NodeMisbehaviour::*flag;
};
constexpr Misbehaviour kMisbehaviours[] = {
    {"ignore_hold", &sim::NodeMisbehaviour::ignore_hold},
    {"lie_enabled", &sim::NodeMisbehaviour::lie_enabled},
    {"ignore_watchdog", &sim::NodeMisbehaviour::ignore_watchdog},
    {"bad_crc", &sim::NodeMisbehaviour::bad_crc},
    {"frozen_counter", &sim::NodeMisbehaviour::frozen_counter},
    {"wrong_echo", &sim::NodeMisbehaviour::wrong_echo},
    {"no_free_run", &sim::NodeMisbehaviour::no_free_run},
    {"classic_frames", &sim::NodeMisbehaviour::classic_frames},
    {"short_frames", &sim::NodeMisbehaviour::short_frames},
    {"flip_wrench_sign", &sim::NodeMisbehaviour::flip_wrench_sign},
    {"unwrapped_yaw", &sim::NodeMisbehaviour::unwrapped_yaw},
    {"resume_without_disable", &sim::NodeMisbehaviour::resume_without_disable},
    {"old_cycle", &sim::NodeMisbehaviour::old_cycle},
    {"no_wrench_bound", &sim::NodeMisbehaviour::no_wrench_bound},
    {"no_limited_bit", &sim::NodeMisbehaviour::no_limited_bit},
    {"no_torque_bound", &sim::NodeMisbehaviour::no_torque_bound},
    {"safe_on_bad_frame", &sim::NodeMisbehaviour::safe_on_bad_frame},
    {"bad_frame_talks", &sim::NodeMisbehaviour::bad_frame_talks},
    // Authentication (docs/authentication.md), named as the conformance cases that catch them:
    {"wrong_key", &sim::NodeMisbehaviour::no_mac_check},
    {"replayed_command", &sim::NodeMisbehaviour::keeps_old_key},
    {"replayed_key_session", &sim::NodeMisbehaviour::any_key_session},
    {"old_session", &sim::NodeMisbehaviour::reuses_nonce},
};

const proto::ValueTable* find_table(const char* table) noexcept {
  std::size_t n = 0;
  const proto::ValueTable* t = proto::value_tables(&n);
  for (std::size_t i = 0; i < n; ++i) {
    if (std::strcmp(t[i].name, table) == 0) {
      return &t[i];
    }
  }
  return nullptr;
}

}  // namespace

std::vector<std::string> node_limits_outside_envelope(sim::NodeRole role, const sim::NodeLimits& limits) {
  const bool master = role == sim::NodeRole::kMaster;
  struct Item {
    const char* what;
    double value;
    const char* unit;
    const char* key;
  };
  const std::array<Item, 4> items = {{
      {"force limit", limits.force_N, "N", master ? "limits.F_m_max_N" : "limits.F_s_max_N"},
      {"torque limit", limits.torque_Nm, "Nm", master ? "limits.M_m_max_Nm" : "limits.M_s_max_Nm"},
      {"force rate limit", limits.force_rate_N_per_s, "N/s",
       master ? "limits.F_m_rate_max_Nps" : "limits.F_s_rate_max_Nps"},
      {"torque rate limit", limits.torque_rate_Nm_per_s, "Nm/s",
       master ? "limits.M_m_rate_max_Nmps" : "limits.M_s_rate_max_Nmps"},
  }};
  std::vector<std::string> out;
  for (const Item& it : items) {
    const EnvelopeRow* row = nullptr;
    for (std::size_t i = 0; i < kEnvelopeCount && row == nullptr; ++i) {
      row = std::strcmp(kEnvelope[i].key, it.key) == 0 ? &kEnvelope[i] : nullptr;
    }
    char b[256];
    if (row == nullptr) {  // fail closed: a bound the tool cannot find is not met
      std::snprintf(b, sizeof b, "%s %.6g %s: no row %s in the envelope", it.what, it.value, it.unit, it.key);
      out.emplace_back(b);
    } else if (!(it.value <= row->max)) {
      std::snprintf(b, sizeof b, "%s %.6g %s above the envelope's %.6g %s (%s)", it.what, it.value, it.unit, row->max,
                    it.unit, it.key);
      out.emplace_back(b);
    }
  }
  return out;
}

const char* value_name(const char* table, std::int64_t value) noexcept {
  const proto::ValueTable* t = find_table(table);
  if (t != nullptr) {
    for (std::size_t i = 0; i < t->count; ++i) {
      if (t->values[i].value == value) {
        return t->values[i].name;
      }
    }
  }
  return "?";
}

bool value_of_name(const char* table, const std::string& name, std::int64_t* value) noexcept {
  const proto::ValueTable* t = find_table(table);
  if (t == nullptr) {
    return false;
  }
  for (std::size_t i = 0; i < t->count; ++i) {
    const char* n = t->values[i].name;
    if (std::strlen(n) != name.size()) {
      continue;
    }
    bool same = true;
    for (std::size_t k = 0; k < name.size() && same; ++k) {
      same = std::toupper(static_cast<unsigned char>(name[k])) == static_cast<unsigned char>(n[k]);
    }
    if (same) {
      *value = t->values[i].value;
      return true;
    }
  }
  return false;
}

std::string value_names(const char* table) {
  std::string s;
  const proto::ValueTable* t = find_table(table);
  if (t != nullptr) {
    for (std::size_t i = 0; i < t->count; ++i) {
      s += (i > 0 ? "|" : "") + std::string(t->values[i].name);
    }
  }
  return s;
}

bool parse_u64(const char* s, std::uint64_t lo, std::uint64_t hi, std::uint64_t* out) noexcept {
  if (s == nullptr || *s < '0' || *s > '9') {
    return false;
  }
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(s, &end, 10);
  if (errno != 0 || end == nullptr || *end != '\0' || v < lo || v > hi) {
    return false;
  }
  *out = v;
  return true;
}

bool parse_double(const char* s, double lo, double hi, double* out) noexcept {
  if (s == nullptr || *s == '\0') {
    return false;
  }
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s, &end);
  if (errno != 0 || end == nullptr || *end != '\0' || !std::isfinite(v) || v < lo || v > hi) {
    return false;
  }
  *out = v;
  return true;
}

bool parse_misbehaviour(const std::string& list, sim::NodeMisbehaviour* out, std::string* error) {
  std::size_t pos = 0;
  while (pos <= list.size()) {
    const std::size_t comma = std::min(list.find(',', pos), list.size());
    const std::string name = list.substr(pos, comma - pos);
    bool found = false;
    for (const Misbehaviour& m : kMisbehaviours) {
      if (name == m.name) {
        out->*(m.flag) = true;
        found = true;
      }
    }
    if (!found) {
      *error = "unknown misbehaviour '" + name + "' (want " + misbehaviour_names() + ", comma-separated)";
      return false;
    }
    pos = comma + 1;
  }
  return true;
}

std::string misbehaviour_names() {
  std::string s;
  for (const Misbehaviour& m : kMisbehaviours) {
    s += (s.empty() ? "" : ", ") + std::string(m.name);
  }
  return s;
}

// ----------------------------------------------------------------- link keys

bool load_keys(const std::string& path, LoadedKeys* out, std::string* error) {
  LoadedKeys k;
  if (!path.empty() && !load_key_store_test_exempt(path, &k.store, error)) {
    return false;
  }
  k.test = holds_test_key(k.store);
  std::string ids;
  for (std::size_t i = 0; i < auth::kLinkCount; ++i) {
    const LinkKey& l = k.store.links[i];
    ids += std::string(i == 0 ? "" : ", ") + link_name(static_cast<auth::Link>(i)) + " " +
           (l.present ? std::to_string(l.key_id) : std::string("none"));
  }
  k.note = (path.empty() ? std::string("the public TEST keys (no --keys)") : "keys " + path) + " (key IDs " + ids +
           (k.test && !path.empty() ? "; public TEST keys among them" : "") + ")";
  *out = k;
  auth::wipe(&k.store, sizeof k.store);
  return true;
}

std::string test_keys_warning(const char* tool, const LoadedKeys& keys) {
  if (!keys.test) {
    return "";
  }
  return std::string(tool) + ": warning: " + keys.note +
         ": public keys, for virtual CAN and tests only (--keys FILE: the cell's store)";
}

StatusAuth::StatusAuth(const KeyStore& store)
    : has_key_(store.link(auth::Link::kConsole).present),
      current_(std::make_unique<LinkEnd>(auth::Link::kConsole, store, 0)),
      candidate_(std::make_unique<LinkEnd>(auth::Link::kConsole, store, 0)) {
  held_.reserve(kHeld);
}

bool StatusAuth::verify(LinkEnd& end, const proto::CanFrame& f, std::uint32_t wire_cycle, bool* have_ref,
                        std::uint64_t* ref) {
  if (*have_ref) {
    const std::uint64_t fr = auth::rebuild_freshness(*ref, wire_cycle);
    if (!end.verify(proto::Msg::kBoxStatus, fr, f)) {
      return false;
    }
    *ref = std::max(*ref, fr);
    return true;
  }
  for (std::uint32_t hi = 0; hi < kCycleHiSearch; ++hi) {
    const std::uint64_t fr = (static_cast<std::uint64_t>(hi) << 32U) | wire_cycle;
    if (end.verify(proto::Msg::kBoxStatus, fr, f)) {
      *have_ref = true;
      *ref = fr;
      return true;
    }
  }
  return false;
}

void StatusAuth::hold(const proto::CanFrame& f, const proto::StatusView& v) {
  if (held_.size() >= kHeld) {
    held_.erase(held_.begin());  // no page 1 vouched for it in time
    ++failed_;
  }
  held_.push_back(Frame{f, v});
}

void StatusAuth::take(const proto::CanFrame& f, const proto::StatusView& v, std::vector<Frame>* out) {
  if (!has_key_) {
    ++failed_;  // nothing to verify with
    return;
  }
  if (v.page != 1) {
    if (trusted_ && verify(*current_, f, v.cycle, &have_ref_, &ref_)) {
      ++verified_;
      out->push_back(Frame{f, v});
    } else {
      hold(f, v);
    }
    return;
  }
  if (trusted_ && v.session == session_) {
    if (!verify(*current_, f, v.cycle, &have_ref_, &ref_)) {
      ++failed_;
      return;
    }
  } else {
    // A Session not trusted yet: its key, and this frame under it.
    if (!candidate_->keyed() || candidate_->session() != v.session) {
      candidate_->use_session(v.session);
    }
    bool have = false;
    std::uint64_t ref = 0;
    if (!verify(*candidate_, f, v.cycle, &have, &ref)) {
      ++failed_;
      return;
    }
    std::swap(current_, candidate_);
    trusted_ = true;
    session_ = v.session;
    have_ref_ = have;
    ref_ = ref;
  }
  // The held page 0 frames, judged again under this (verified) Session.
  for (const Frame& h : held_) {
    if (verify(*current_, h.frame, h.view.cycle, &have_ref_, &ref_)) {
      ++verified_;
      out->push_back(h);
    } else {
      ++failed_;
    }
  }
  held_.clear();
  ++verified_;
  out->push_back(Frame{f, v});
}

}  // namespace cutbox::tools
