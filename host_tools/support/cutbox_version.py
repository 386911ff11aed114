"""--version for cutbox's Python tools, saying what the C++ tools' --version says
(rtos_shim/command_line.h): "<tool> <git commit> (parameter schema 0x<hash> v<N>)".

The commit is `git describe --always --dirty --abbrev=12` of the repository the
tool runs from ("unknown" outside a work tree, or $CUTBOX_GIT_COMMIT when set);
the schema hash is computed from config/params.toml the way the build computes
kParamSchemaHash (host_tools/params/gen_params.py). Both are computed only when
--version is asked for, so a tool's start-up does not pay for them.

    import cutbox_version
    cutbox_version.add_version_argument(parser)
"""

import argparse
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__))))


def git_commit(repo: str = REPO) -> str:
    env = os.environ.get("CUTBOX_GIT_COMMIT")
    if env:
        return env
    try:
        r = subprocess.run(["git", "-C", repo, "describe", "--always", "--dirty", "--abbrev=12"],
                           capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return r.stdout.strip() if r.returncode == 0 and r.stdout.strip() else "unknown"


def schema_text(repo: str = REPO) -> str:
    """"(parameter schema 0x........ vN)" of config/params.toml, or "(parameter schema unknown)"."""
    sys.path.insert(0, os.path.join(repo, "host_tools", "params"))
    try:
        import gen_params  # pylint: disable=import-outside-toplevel
        schema = gen_params.load_schema(os.path.join(repo, "config", "params.toml"))
        return f"(parameter schema 0x{gen_params.schema_hash(schema):08X} v{schema.version})"
    except Exception:  # pylint: disable=broad-except  # a --version never fails
        return "(parameter schema unknown)"
    finally:
        sys.path.pop(0)


def version_text(prog: str) -> str:
    return f"{prog} {git_commit()} {schema_text()}"


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0,
                         help=help or "print the version (git commit, parameter schema) and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text(parser.prog))
        parser.exit(0)


def add_version_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action=_VersionAction)
