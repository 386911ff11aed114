"""Paths and helpers shared by the study tests."""

import importlib.machinery
import importlib.util
import io
import os
import sys
from contextlib import redirect_stderr, redirect_stdout

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
ANALYSIS_DIR = os.path.join(REPO, "host_tools", "analysis")
STUDY = os.path.join(ANALYSIS_DIR, "cutbox-study")
FAKE_TRIAL = os.path.join(HERE, "fake_trial.py")
PYTHON = "/usr/bin/python3"
HEADER = "subject,mode,shape,time_s,error_mm,max_lat_N,mean_lat_N,roughness_mm"

if ANALYSIS_DIR not in sys.path:
    sys.path.insert(0, ANALYSIS_DIR)


def load_script(path, name):
    loader = importlib.machinery.SourceFileLoader(name, path)
    spec = importlib.util.spec_from_loader(name, loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


def run_main(mod, argv):
    """(exit code, stdout, stderr) of an in-process run of a CLI's main()."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = mod.main(argv)
        except SystemExit as e:
            code = e.code
    return code, out.getvalue(), err.getvalue()
