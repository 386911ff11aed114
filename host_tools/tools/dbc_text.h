// The DBC text of the protocol table (proto::messages(), proto::value_tables()),
// as config/cutbox.dbc holds it; cutbox_dbc.cc prints and checks it.
#pragma once

#include <string>

namespace cutbox {

/// The DBC into *out; false with *error when the table holds what a DBC cannot
/// carry (non-ASCII text, a multiplexing a DBC reader would decode ambiguously).
bool make_dbc(std::string* out, std::string* error);

}  // namespace cutbox
