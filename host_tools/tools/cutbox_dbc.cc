// cutbox-dbc: prints config/cutbox.dbc from the protocol table
// (proto::messages(), proto::value_tables()): the one source of truth for
// frames and signals. The committed DBC must be exactly this output (ctest
// dbc_up_to_date runs `cutbox-dbc --check config/cutbox.dbc`).
//
// What the DBC carries beyond the layout: CAN FD (VFrameFormat 14 =
// StandardCAN_FD per message, BusType "CAN FD"), GenMsgCycleTime (ms; 0 = on
// demand or optional), the E2E data ID of each message (E2EDataId), the value
// tables, and "NA" for the raw value reserved as not available.
//
// Multiplexed messages (SignalDef::mux; BOX_STATUS by Page, BOX_TRACE by
// TareSel) use the DBC's simple multiplexing: the selector is "SG_ Page M :",
// a page's signals "SG_ Name m<page> :", the signals of every frame plain.
// Signals of different pages may share bits; the table is checked for one
// selector per message, pages within the selector's raw range and no overlap
// within a page (a DBC reader would decode such a frame ambiguously).
//
// Exit: 0 printed / up to date; 1 --check found a difference (or the table
// holds text a DBC cannot carry); 2 usage.
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "command_line.h"
#include "dbc_text.h"

namespace cutbox {
namespace {

constexpr const char* kSynopsis =
    "cutbox-dbc                 print the DBC to stdout\n"
    "cutbox-dbc --check FILE    exit 1 (with the first difference) unless FILE is exactly that";
constexpr const char* kFooter =
    "Exit: 0 printed / up to date; 1 --check found a difference (or the table holds text a DBC\n"
    "cannot carry); 2 usage.";

constexpr const char* kRegenerate = "regenerate with: build/bin/cutbox-dbc > config/cutbox.dbc";

int check(const char* path, const std::string& dbc) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "cutbox-dbc: cannot read %s\n%s\n", path, kRegenerate);
    return 1;
  }
  // Read through a stringstream: GCC 12 at -O2 reports a false -Wnull-dereference
  // inside istreambuf_iterator's string constructor.
  std::ostringstream whole;
  whole << in.rdbuf();
  const std::string have = whole.str();
  if (have == dbc) {
    std::printf("cutbox-dbc: %s is up to date\n", path);
    return 0;
  }
  std::istringstream a(have);
  std::istringstream b(dbc);
  std::string la;
  std::string lb;
  int line = 0;
  while (true) {
    ++line;
    const bool ga = static_cast<bool>(std::getline(a, la));
    const bool gb = static_cast<bool>(std::getline(b, lb));
    if (!ga && !gb) {
      break;  // only the final newline differs
    }
    if (ga != gb || la != lb) {
      std::fprintf(stderr, "cutbox-dbc: %s differs from the protocol table at line %d\n  file:  %s\n  table: %s\n",
                   path, line, ga ? la.c_str() : "(end of file)", gb ? lb.c_str() : "(end of output)");
      break;
    }
  }
  std::fprintf(stderr, "%s\n", kRegenerate);
  return 1;
}

int run(int argc, char** argv) {
  auto app = cli::make_app("cutbox-dbc", kSynopsis, "Prints config/cutbox.dbc from the protocol table.", kFooter);
  std::string check_path;
  app->add_option("--check", check_path, "Compare FILE with the DBC instead of printing it")->type_name("FILE");
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }
  std::string dbc;
  std::string error;
  if (!make_dbc(&dbc, &error)) {
    std::fprintf(stderr, "cutbox-dbc: %s\n", error.c_str());
    return 1;
  }
  if (!check_path.empty()) {
    return check(check_path.c_str(), dbc);
  }
  std::fwrite(dbc.data(), 1, dbc.size(), stdout);
  return std::fflush(stdout) == 0 ? 0 : 1;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
