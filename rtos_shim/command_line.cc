#include "command_line.h"

#include <cstdio>
#include <iostream>
#include <sstream>
#include <utility>

#include "cutbox/params_generated.h"

namespace cutbox::cli {
namespace {

// The formatter of one application: its hand-written synopsis replaces CLI11's
// generated "Usage: [OPTIONS]" line, so the usage names what the program needs;
// the help starts with it, then the description.
class Formatter final : public CLI::Formatter {
 public:
  explicit Formatter(std::string usage_lines) : usage_(std::move(usage_lines)) { column_width(26); }
  std::string make_description(const CLI::App* /*app*/) const override { return ""; }
  std::string make_usage(const CLI::App* app, std::string /*name*/) const override {
    const std::string& d = app->get_description();
    return d.empty() ? usage_ : usage_ + "\n" + d + "\n";
  }
  const std::string& usage_lines() const noexcept { return usage_; }

 private:
  std::string usage_;
};

std::string usage_lines(const std::string& synopsis) {
  std::string out;
  std::istringstream in(synopsis);
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    out += first ? "usage: " : "       ";
    out += line;
    out += '\n';
    first = false;
  }
  return out;
}

void configure(CLI::App& app, const std::string& synopsis, const std::string& footer) {
  app.formatter(std::make_shared<Formatter>(usage_lines(synopsis)));
  app.set_help_flag("-h,--help", "Print this help and exit");
  if (!footer.empty()) app.footer(footer);
}

// The innermost subcommand the command line selected (the app itself when none).
const CLI::App& innermost(const CLI::App& app) {
  const CLI::App* cur = &app;
  for (;;) {
    const auto subs = cur->get_subcommands();
    if (subs.empty()) return *cur;
    cur = subs.back();
  }
}

std::string root_name(const CLI::App& app) {
  const CLI::App* cur = &app;
  while (cur->get_parent() != nullptr) cur = cur->get_parent();
  return cur->get_name();
}

}  // namespace

std::string version_text(const std::string& tool) {
  char schema[64];
  std::snprintf(schema, sizeof schema, "(parameter schema 0x%08X v%u)", static_cast<unsigned>(kParamSchemaHash),
                static_cast<unsigned>(kParamSchemaVersion));
  return tool + " " + git_commit() + " " + schema;
}

std::unique_ptr<CLI::App> make_app(const std::string& name, const std::string& synopsis, const std::string& description,
                                   const std::string& footer) {
  auto app = std::make_unique<CLI::App>(description, name);
  configure(*app, synopsis, footer);
  // One command line, at most one command: a second command word is a usage
  // error, never a second command sharing the first one's options.
  app->require_subcommand(0, 1);
  // An option given twice: the last one counts (getopt's rule, so a script can
  // override a default it passed earlier). Subcommands inherit it. Options that
  // collect several values (std::vector) keep them all.
  app->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app->set_version_flag("--version", version_text(name), "Print the version (git commit, parameter schema) and exit");
  return app;
}

CLI::App* add_subcommand(CLI::App& parent, const std::string& name, const std::string& synopsis,
                         const std::string& description, const std::string& footer) {
  CLI::App* sub = parent.add_subcommand(name, description);
  configure(*sub, synopsis, footer);
  return sub;
}

std::string usage(const CLI::App& app) {
  const auto* f = dynamic_cast<const Formatter*>(app.get_formatter().get());
  return f != nullptr ? f->usage_lines() : std::string("usage: ") + app.get_name() + " [OPTIONS]\n";
}

int usage_error(const CLI::App& app, const std::string& what) {
  std::cerr << root_name(app) << ": " << what << "\n" << usage(app) << "Try '" << root_name(app) << " --help'.\n";
  return 2;
}

int parse(CLI::App& app, int argc, const char* const* argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << innermost(app).help();
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    std::cout << app.help("", CLI::AppFormatMode::All);
    return 0;
  } catch (const CLI::CallForVersion& e) {
    std::cout << e.what() << "\n";
    return 0;
  } catch (const CLI::ParseError& e) {
    return usage_error(innermost(app), e.what());
  }
  return -1;
}

}  // namespace cutbox::cli
