// The DBC text of the protocol table; the generator of cutbox-dbc (cutbox_dbc.cc
// tells what it carries).
#include "dbc_text.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <system_error>

#include "cutbox/params_generated.h"
#include "cutbox/protocol.h"

namespace cutbox {
namespace {

/// Shortest text that reads back as the same double.
std::string num(double v) {
  char buf[64];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::fixed);
  return std::string(buf, r.ptr);
}

bool ascii_printable(const char* s) {
  for (; *s != '\0'; ++s) {
    const auto c = static_cast<unsigned char>(*s);
    if (c < 0x20 || c > 0x7E) {
      return false;
    }
  }
  return true;
}

std::string quoted(const char* s) {
  std::string out = "\"";
  for (; *s != '\0'; ++s) {
    if (*s == '"' || *s == '\\') {
      out += '\\';
    }
    out += *s;
  }
  return out + "\"";
}

/// GenMsgCycleTime (ms) of the default parameters: commands and states every
/// cycle, BOX_STATUS as Box sends it (100 Hz), the rest 0 (on demand / optional).
std::uint32_t cycle_time_ms(proto::Msg m) {
  const std::uint32_t period_us = default_params().loop.period_us;
  switch (m) {
    case proto::Msg::kMasterCmd:
    case proto::Msg::kSlaveCmd:
    case proto::Msg::kMasterState:
    case proto::Msg::kSlaveState:
      return (period_us + 500U) / 1000U;
    case proto::Msg::kBoxStatus: {
      const std::uint32_t every = std::max<std::uint32_t>(1U, (10000U + period_us / 2U) / period_us);
      return (every * period_us + 500U) / 1000U;
    }
    case proto::Msg::kOperatorCmd:
    case proto::Msg::kBoxTrace:
    case proto::Msg::kKeyHelloMaster:
    case proto::Msg::kKeyHelloSlave:
    case proto::Msg::kKeyHelloConsole:
    case proto::Msg::kKeySession:
      return 0;
  }
  return 0;
}

/// The multiplex indicator of a signal: "" (in every frame), " M" (the page
/// selector) or " m<page>" (only in frames whose selector is <page>).
std::string mux_text(const proto::SignalDef& s) {
  if (s.mux == proto::kMuxSelector) {
    return " M";
  }
  if (s.mux >= 0) {
    return " m" + std::to_string(static_cast<int>(s.mux));
  }
  return "";
}

/// Raw value of a signal's "not available" marker (the most negative raw).
long long na_raw(const proto::SignalDef& s) { return -(1LL << (s.length - 1U)); }

/// Whether two signals of one message can be in the same frame: both in every
/// frame, or one of them in every frame, or both on the same page.
bool same_frame(const proto::SignalDef& a, const proto::SignalDef& b) {
  return a.mux < 0 || b.mux < 0 || a.mux == b.mux;
}

/// The multiplexing rules a DBC reader relies on (see the header comment).
bool check_layout(const proto::MessageDef& m, std::string* error) {
  const std::size_t sel = proto::mux_selector(m);
  std::size_t selectors = 0;
  for (std::size_t i = 0; i < m.signal_count; ++i) {
    const proto::SignalDef& s = m.signals[i];
    const std::string name = std::string(m.name) + "." + s.name;
    if (s.length == 0 || s.length > 64 || s.start_bit + s.length > 8U * m.len) {
      *error = name + " does not fit in the frame";
      return false;
    }
    if (s.mux == proto::kMuxSelector) {
      ++selectors;
    } else if (s.mux >= 0) {
      if (sel >= m.signal_count) {
        *error = name + " belongs to page " + std::to_string(static_cast<int>(s.mux)) +
                 " but the message has no page selector";
        return false;
      }
      if (m.signals[sel].length < 64 && static_cast<std::uint64_t>(s.mux) >> m.signals[sel].length != 0) {
        *error = name + " is on a page its selector cannot carry";
        return false;
      }
    } else if (s.mux != proto::kMuxAlways) {
      *error = name + " has an unknown multiplex value";
      return false;
    }
    for (std::size_t j = 0; j < i; ++j) {
      const proto::SignalDef& t = m.signals[j];
      const bool disjoint = s.start_bit + s.length <= t.start_bit || t.start_bit + t.length <= s.start_bit;
      if (!disjoint && same_frame(s, t)) {
        *error = name + " overlaps " + t.name + " in the same frame";
        return false;
      }
      if (std::string(s.name) == t.name) {
        *error = name + " is defined twice";
        return false;
      }
    }
  }
  if (selectors > 1) {
    *error = std::string(m.name) + " has more than one page selector";
    return false;
  }
  return true;
}

}  // namespace

bool make_dbc(std::string* out, std::string* error) {
  std::ostringstream o;
  const auto& msgs = proto::messages();
  std::size_t table_count = 0;
  const proto::ValueTable* tables = proto::value_tables(&table_count);

  // Text checks first: a DBC is ISO-8859-1 and its strings are one line.
  for (const proto::MessageDef& m : msgs) {
    if (!ascii_printable(m.comment)) {
      *error = std::string("non-ASCII or control character in the comment of ") + m.name;
      return false;
    }
    for (std::size_t i = 0; i < m.signal_count; ++i) {
      if (!ascii_printable(m.signals[i].comment) || !ascii_printable(m.signals[i].unit)) {
        *error = std::string("non-ASCII or control character in ") + m.name + "." + m.signals[i].name;
        return false;
      }
    }
  }

  for (const proto::MessageDef& m : msgs) {
    if (!check_layout(m, error)) {
      return false;
    }
  }

  o << "VERSION \"cutbox: generated by cutbox-dbc from firmware/src/protocol.cc, do not edit\"\n\n\n";
  o << "NS_ :\n";
  for (const char* ns : {"NS_DESC_",     "CM_",
                         "BA_DEF_",      "BA_",
                         "VAL_",         "CAT_DEF_",
                         "CAT_",         "FILTER",
                         "BA_DEF_DEF_",  "EV_DATA_",
                         "ENVVAR_DATA_", "SGTYPE_",
                         "SGTYPE_VAL_",  "BA_DEF_SGTYPE_",
                         "BA_SGTYPE_",   "SIG_TYPE_REF_",
                         "VAL_TABLE_",   "SIG_GROUP_",
                         "SIG_VALTYPE_", "SIGTYPE_VALTYPE_",
                         "BO_TX_BU_",    "BA_DEF_REL_",
                         "BA_REL_",      "BA_DEF_DEF_REL_",
                         "BU_SG_REL_",   "BU_EV_REL_",
                         "BU_BO_REL_",   "SG_MUL_VAL_"}) {
    o << "\t" << ns << "\n";
  }
  o << "\nBS_:\n\n";
  o << "BU_: BOX MASTER SLAVE CONSOLE\n\n";

  for (std::size_t t = 0; t < table_count; ++t) {
    o << "VAL_TABLE_ " << tables[t].name;
    for (std::size_t v = 0; v < tables[t].count; ++v) {
      o << " " << tables[t].values[v].value << " " << quoted(tables[t].values[v].name);
    }
    o << " ;\n";
  }
  o << "\n";

  for (const proto::MessageDef& m : msgs) {
    o << "\nBO_ " << m.id << " " << m.name << ": " << static_cast<unsigned>(m.len) << " " << m.sender << "\n";
    for (std::size_t i = 0; i < m.signal_count; ++i) {
      const proto::SignalDef& s = m.signals[i];
      o << " SG_ " << s.name << mux_text(s) << " : " << s.start_bit << "|" << static_cast<unsigned>(s.length) << "@1"
        << (s.is_signed ? "-" : "+") << " (" << num(s.scale) << "," << num(s.offset) << ") [" << num(s.min) << "|"
        << num(s.max) << "] " << quoted(s.unit) << " " << m.receivers << "\n";
    }
  }
  o << "\n\n";

  o << "CM_ BU_ BOX \"the cutbox controller: sends the commands and BOX_STATUS every cycle\";\n";
  o << "CM_ BU_ MASTER \"haptic master node (Virtuose-class gateway)\";\n";
  o << "CM_ BU_ SLAVE \"slave robot node (Panda-class gateway) holding the blade\";\n";
  o << "CM_ BU_ CONSOLE \"operator console: engage, disengage, reset\";\n";
  for (const proto::MessageDef& m : msgs) {
    char id_text[16];
    std::snprintf(id_text, sizeof(id_text), "0x%04X", static_cast<unsigned>(m.data_id));
    const std::string c = std::string(m.comment) + "; E2E data ID " + id_text;
    o << "CM_ BO_ " << m.id << " " << quoted(c.c_str()) << ";\n";
    for (std::size_t i = 0; i < m.signal_count; ++i) {
      const proto::SignalDef& s = m.signals[i];
      std::string sc = s.comment;
      if (s.has_na) {
        sc += " (raw " + std::to_string(na_raw(s)) + ": not available)";
      }
      o << "CM_ SG_ " << m.id << " " << s.name << " " << quoted(sc.c_str()) << ";\n";
    }
  }

  o << "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n";
  o << "BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"reserved\","
       "\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\","
       "\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n";
  o << "BA_DEF_ BO_ \"E2EDataId\" HEX 0 65535;\n";
  o << "BA_DEF_ \"BusType\" STRING;\n";
  o << "BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n";
  o << "BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN_FD\";\n";
  o << "BA_DEF_DEF_ \"E2EDataId\" 0;\n";
  o << "BA_DEF_DEF_ \"BusType\" \"CAN FD\";\n";
  o << "BA_ \"BusType\" \"CAN FD\";\n";
  for (std::size_t k = 0; k < msgs.size(); ++k) {
    const proto::MessageDef& m = msgs[k];
    o << "BA_ \"GenMsgCycleTime\" BO_ " << m.id << " " << cycle_time_ms(static_cast<proto::Msg>(k)) << ";\n";
    o << "BA_ \"VFrameFormat\" BO_ " << m.id << " 14;\n";
    o << "BA_ \"E2EDataId\" BO_ " << m.id << " " << m.data_id << ";\n";
  }

  for (const proto::MessageDef& m : msgs) {
    for (std::size_t i = 0; i < m.signal_count; ++i) {
      const proto::SignalDef& s = m.signals[i];
      if (s.value_table != nullptr) {
        const proto::ValueTable* vt = nullptr;
        for (std::size_t t = 0; t < table_count; ++t) {
          if (std::string(tables[t].name) == s.value_table) {
            vt = &tables[t];
          }
        }
        if (vt == nullptr) {
          *error = std::string("unknown value table ") + s.value_table + " of " + m.name + "." + s.name;
          return false;
        }
        o << "VAL_ " << m.id << " " << s.name;
        for (std::size_t v = 0; v < vt->count; ++v) {
          o << " " << vt->values[v].value << " " << quoted(vt->values[v].name);
        }
        o << " ;\n";
      } else if (s.has_na) {
        o << "VAL_ " << m.id << " " << s.name << " " << na_raw(s) << " \"NA\" ;\n";
      }
    }
  }
  *out = o.str();
  return true;
}

}  // namespace cutbox
