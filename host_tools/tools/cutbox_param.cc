// cutbox-param: the parameter image tool (docs/param_image.md).
//
//   cutbox-param compile SRC -o IMAGE       TOML source -> image (sequence 0)
//   cutbox-param show IMAGE                 header and every value with its unit
//   cutbox-param diff A B                   changed values; A, B images or sources
//   cutbox-param verify IMAGE               integrity and validate(); every reason
//   cutbox-param flash IMAGE --store FILE   into the A/B store (created when missing)
//   cutbox-param read --store FILE -o IMAGE the image the box would boot with
//
// A cell image (image.target = cell) must also lie inside the safety envelope
// (firmware/include/cutbox/envelope.h, docs/envelope.md): compile, verify, show
// and flash refuse one outside it, naming the parameter, its value, the bound and
// the derivation. An emulator image is not held to the envelope (the box boots it
// only with the daemon's --emulator); the tool says so.
//
// Exit codes: 0 success (diff: no difference), 1 failure or invalid input (diff:
// different), 2 usage error (diff: trouble reading an input, as diff(1)).
#include <algorithm>
#include <string>
#include <vector>

#include "command_line.h"
#include "param_tool.h"

namespace {

namespace pt = cutbox::param_tool;
namespace cli = cutbox::cli;

constexpr const char* kSynopsis =
    "cutbox-param compile SRC -o IMAGE\n"
    "cutbox-param show IMAGE\n"
    "cutbox-param diff A B\n"
    "cutbox-param verify IMAGE\n"
    "cutbox-param flash IMAGE --store FILE\n"
    "cutbox-param read --store FILE -o IMAGE";
constexpr const char* kFooter =
    "SRC is a TOML parameter source (values over the defaults, or config/params.toml);\n"
    "diff takes images or sources. Exit 0 ok, 1 invalid/failed (diff: differ), 2 usage.";

const std::vector<std::string> kCommands = {"compile", "show", "diff", "verify", "flash", "read"};

}  // namespace

int main(int argc, char** argv) {
  auto app = cli::make_app("cutbox-param", kSynopsis, "", kFooter);
  std::string src;
  std::string image;
  std::string image_b;
  std::string out_path;
  std::string store;
  CLI::App* compile =
      cli::add_subcommand(*app, "compile", "cutbox-param compile SRC -o IMAGE", "TOML source -> image (sequence 0)");
  compile->add_option("SRC", src, "TOML parameter source")->required();
  compile->add_option("-o", out_path, "The image to write")->type_name("IMAGE")->required();
  CLI::App* show = cli::add_subcommand(*app, "show", "cutbox-param show IMAGE", "Header and every value with its unit");
  show->add_option("IMAGE", image, "The image")->required();
  CLI::App* diff = cli::add_subcommand(*app, "diff", "cutbox-param diff A B", "Changed values; A, B images or sources");
  diff->add_option("A", image, "Image or source")->required();
  diff->add_option("B", image_b, "Image or source")->required();
  CLI::App* verify = cli::add_subcommand(*app, "verify", "cutbox-param verify IMAGE",
                                         "Integrity, validate() and the safety envelope; every reason");
  verify->add_option("IMAGE", image, "The image")->required();
  CLI::App* flash = cli::add_subcommand(*app, "flash", "cutbox-param flash IMAGE --store FILE",
                                        "Into the A/B store (created when missing)");
  flash->add_option("IMAGE", image, "The image")->required();
  flash->add_option("--store", store, "The A/B parameter store")->type_name("FILE")->required();
  CLI::App* read =
      cli::add_subcommand(*app, "read", "cutbox-param read --store FILE -o IMAGE", "The image the box would boot with");
  read->add_option("--store", store, "The A/B parameter store")->type_name("FILE")->required();
  read->add_option("-o", out_path, "The image to write")->type_name("IMAGE")->required();

  std::vector<const char*> args(argv, argv + argc);
  if (argc >= 2 && std::string(argv[1]) == "help") {
    args[1] = "--help";
  }
  if (argc < 2) {
    return cli::usage_error(*app, "missing command");
  }
  const std::string cmd = argv[1];
  if (cmd[0] != '-' && std::find(kCommands.begin(), kCommands.end(), cmd) == kCommands.end() && cmd != "help") {
    return cli::usage_error(*app, "unknown command '" + cmd + "'");
  }
  const int code = cli::parse(*app, static_cast<int>(args.size()), args.data());
  if (code >= 0) {
    return code;
  }
  if (compile->parsed()) return pt::cmd_compile(src, out_path);
  if (show->parsed()) return pt::cmd_show(image);
  if (diff->parsed()) return pt::cmd_diff(image, image_b);
  if (verify->parsed()) return pt::cmd_verify(image);
  if (flash->parsed()) return pt::cmd_flash(image, store);
  if (read->parsed()) return pt::cmd_read(store, out_path);
  return cli::usage_error(*app, "missing command");
}
