// The fault matrix's reports (cutbox-faults): the table on stdout, the
// markdown of docs/fault_matrix.md, the JSON of every row.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {

/// The latency column: "-" when nothing was detected, else "n" or "n (<= bound)".
std::string latency_text(const Result& r);

/// Prints the table (and, with `verbose`, each row's injection and note) and the
/// counts to stdout. Returns the number of rows that failed.
std::size_t print_table(const std::vector<Result>& res, bool verbose);

/// docs/fault_matrix.md: the table, the date, the commit and `cmdline`.
bool write_markdown(const std::string& path, const std::vector<Result>& res, const std::string& cmdline);

/// Every row as JSON: {"date", "source", "rows": [{"name", ...}]}.
bool write_json(const std::string& path, const std::vector<Result>& res);

}  // namespace cutbox::faults
