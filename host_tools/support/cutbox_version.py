#!/usr/bin/python3
"""--version for cutbox's Python and bash tools, saying what the C++ tools' --version says
(rtos_shim/command_line.h): "<tool> <git commit> (parameter schema 0x<hash> v<N>)".

The commit is what `git describe --always --dirty --abbrev=12` says of the
repository the tool runs from (rtos_shim/version.cmake), found without writing
the index (the dirty check is `git status` with GIT_OPTIONAL_LOCKS=0; describe
--dirty would refresh and rewrite it): "unknown" outside a work tree, or
$CUTBOX_GIT_COMMIT when set (as the build's COMMIT). The schema hash is
computed from config/params.toml the way the build computes kParamSchemaHash
(host_tools/params/gen_params.py). Both are computed only when --version is
asked for, so a tool's start-up does not pay for them.

From Python, with this directory on sys.path (relative to the tool's realpath):

    import cutbox_version
    cutbox_version.add_version_argument(parser)

From bash (the line on stdout, exit 0):

    /usr/bin/python3 host_tools/support/cutbox_version.py PROG
"""

import argparse
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__))))


def _git(repo: str, *args: str) -> str | None:
    """stdout of `git -C repo ARGS` stripped, or None when git fails or is missing."""
    env = dict(os.environ, GIT_OPTIONAL_LOCKS="0")
    try:
        r = subprocess.run(["git", "-C", repo, *args], capture_output=True, text=True, timeout=10,
                           check=False, env=env, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def git_commit(repo: str = REPO) -> str:
    env = os.environ.get("CUTBOX_GIT_COMMIT")
    if env:
        return env
    commit = _git(repo, "describe", "--always", "--abbrev=12")
    if not commit:
        # An install (<prefix>/share/cutbox, no work tree): the commit it was built from.
        try:
            with open(os.path.join(repo, "commit"), encoding="utf-8") as f:
                return f.read().strip() or "unknown"
        except OSError:
            return "unknown"
    # Tracked files changed against HEAD (staged or not), as describe --dirty counts them.
    status = _git(repo, "status", "--porcelain", "--untracked-files=no")
    return commit + "-dirty" if status else commit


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        allow_abbrev=False,
        prog="cutbox_version.py",
        description="Print the --version line of the tool PROG: "
                    "\"PROG <git commit> (parameter schema 0x<hash> v<N>)\" (for the bash tools).")
    ap.add_argument("tool", metavar="PROG", help="the tool's name, as its usage names it")
    add_version_argument(ap)
    a = ap.parse_args(argv)
    print(version_text(a.tool))
    return 0


if __name__ == "__main__":
    sys.exit(main())
