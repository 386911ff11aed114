"""The simulated study (Rahal et al. 2019, Sec. III) around cutbox-trial.

One Python process runs the whole study: it plans the trials (subjects x
modes x shapes, a randomized, balanced order per subject), runs the trial
binary J at a time (each trial is its own cutbox-trial process; threads only
wait on them), computes the metrics of every finished trial in this process
with trial.analyze_frames_bin (the one definition in docs/analysis.md, from
the SLAVE_STATE frames of the trial's candump log, which cutbox-trial also
writes to slave_state.bin; trial.analyze_log of the log when it did not),
and writes results.csv, trials.csv, the report
(report.write_report: mean/SEM table, RM ANOVA with Mauchly and
Greenhouse-Geisser, Bonferroni post hoc, Fig. 4, the paper's claims), per-trial
plots, report.md and manifest.json. The sensitivity study reruns it with each
main model constant at -50 % and +50 % and compares the ranking of the modes
per metric with the baseline.

Trials that do not complete (the binary reports timeout or fault, exits
nonzero, is killed, or its log holds no usable trial) keep their row in
results.csv with empty metric cells and are listed in trials.csv with their
outcome; the ANOVA is listwise (a subject with an empty cell of a metric is
left out of that metric's ANOVA, and the report names the subject), the
mean/SEM table uses the completed trials only. See docs/study.md.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import METRIC_NAMES, RESULT_COLUMNS

__all__ = [
    "StudyError",
    "TrialSpec",
    "Constant",
    "trial_order",
    "default_trial_bin",
    "check_trial_bin",
    "list_models",
    "parse_models_listing",
    "plan_trials",
    "run_study",
    "sensitivity_variants",
    "mode_ranking",
    "compare_rankings",
    "write_sensitivity",
    "run_sensitivity",
    "table1_comparison",
    "TRIAL_COLUMNS",
]

MODES = ("T", "U", "C")
SHAPES = ("L", "B", "S")
OUTCOME_COMPLETED = "completed"

# trials.csv: every planned trial, in run order, with its outcome.
TRIAL_COLUMNS = (
    "study", "subject", "subject_index", "position", "mode", "shape", "seed", "outcome", "exit_code",
    "wall_s", "sim_s", "analysis", "in_results", *METRIC_NAMES, "n_samples", "n_contact", "trial_metrics_diff", "dir",
    "message",
)

# cutbox-trial's exit status (its usage text): 0 completed, 3 timeout, 4 fault,
# 1 bad input or analysis failure, 2 usage.
EXIT_OUTCOMES = {0: OUTCOME_COMPLETED, 3: "timeout", 4: "fault", 1: "error", 2: "usage_error"}

# The paper's Table I: the significant post-hoc pairs of the control mode
# (Bonferroni). Main effects: (a, b); simple main effects: (a, b, shape).
PAPER_MODE_PAIRS = {
    "time_s": [],
    "error_mm": [("T", "U"), ("U", "C"), ("T", "C")],
    "max_lat_N": [("T", "C", "B"), ("T", "C", "S"), ("T", "U", "S")],
    "mean_lat_N": [("T", "C"), ("U", "C")],
    "roughness_mm": [("T", "U"), ("T", "C")],
}


class StudyError(RuntimeError):
    """A study cannot run (missing trial binary, bad model listing, bad output dir)."""


# ---------------------------------------------------------------- order


def _latin_block(n: int, rng: np.random.Generator) -> np.ndarray:
    """n x n Latin square: cyclic square with rows, columns and symbols permuted."""
    base = (np.arange(n)[:, None] + np.arange(n)[None, :]) % n
    rows = rng.permutation(n)
    cols = rng.permutation(n)
    sym = rng.permutation(n)
    return sym[base[rows][:, cols]]


def trial_order(n_subjects: int, modes=MODES, shapes=SHAPES, seed: int = 1) -> dict:
    """{subject index (1-based): [(mode, shape), ...]} in run order.

    Each subject runs every mode x shape cell once, in a random order. The
    subjects come in blocks of k = len(modes) * len(shapes): each block is a
    random k x k Latin square (row i = the order of the block's i-th subject),
    so within a full block every cell appears at every position exactly once
    (position balanced, no cell systematically early or late). Block b is
    drawn from numpy's PCG64 seeded with (seed, b), so a subject's order
    depends on the seed and its own index only: the first 5 subjects of a
    12-subject study have the orders of a 5-subject study with that seed.
    """
    if n_subjects < 1:
        raise ValueError("need at least one subject")
    cells = list(itertools.product(modes, shapes))
    k = len(cells)
    out = {}
    for b in range((n_subjects + k - 1) // k):
        sq = _latin_block(k, np.random.default_rng([int(seed) & 0xFFFFFFFF, int(seed) >> 32, b]))
        for i in range(k):
            s = b * k + i + 1
            if s > n_subjects:
                break
            out[s] = [cells[j] for j in sq[i]]
    return out


def subject_label(index: int) -> str:
    return f"s{index:02d}"


# ---------------------------------------------------------------- binary and models


def repo_root() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", ".."))


def data_dir_of(trial_bin: str) -> str:
    """Where a cutbox binary finds its data, as rtos_shim/data_dir.h computes it:
    <prefix>/share/cutbox beside its bin/ (an install, or a build tree, whose
    share/cutbox links to the sources and the compiled images)."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.realpath(trial_bin))), "share", "cutbox")


def default_trial_bin() -> str:
    """$CUTBOX_BIN_DIR/cutbox-trial, else build/release/bin/cutbox-trial of this checkout, else (an
    install: this package under <prefix>/share/cutbox) <prefix>/bin/cutbox-trial."""
    d = os.environ.get("CUTBOX_BIN_DIR")
    if d:
        return os.path.join(d, "cutbox-trial")
    built = os.path.join(repo_root(), "build", "release", "bin", "cutbox-trial")
    installed = os.path.normpath(os.path.join(repo_root(), "..", "..", "bin", "cutbox-trial"))
    return installed if not os.path.exists(built) and os.path.exists(installed) else built


def check_trial_bin(path: str) -> str:
    """The absolute path; StudyError naming it when it is missing or not executable."""
    if not os.path.exists(path):
        raise StudyError(
            f"trial binary not found: {path} (build it with `cmake --build build/release --target cutbox-trial`, "
            "or pass --trial-bin PATH or set CUTBOX_BIN_DIR)")
    if not os.path.isfile(path) or not os.access(path, os.X_OK):
        raise StudyError(f"trial binary is not an executable file: {path}")
    return os.path.abspath(path)


@dataclass
class Constant:
    key: str
    value: float
    unit: str
    sensitivity: bool


def parse_models_listing(text: str) -> list:
    """Lines `key value unit sensitivity(0/1)` (blank and '#' lines skipped)."""
    out = []
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) != 4 or parts[3] not in ("0", "1"):
            raise StudyError(f"--list-models line {lineno}: expected `key value unit 0|1`, got {s!r}")
        try:
            v = float(parts[1])
        except ValueError as e:
            raise StudyError(f"--list-models line {lineno}: value {parts[1]!r} is not a number") from e
        out.append(Constant(parts[0], v, parts[2], parts[3] == "1"))
    if not out:
        raise StudyError("--list-models printed no constants")
    return out


_HELP_CACHE: dict = {}


def trial_bin_has_flag(trial_bin: str, flag: str) -> bool:
    """Whether `trial_bin --help` lists flag (an older binary, or a stand-in,
    may not have --no-csv: the study then lets it write trial.csv)."""
    key = (trial_bin, os.path.getmtime(trial_bin) if os.path.exists(trial_bin) else None)
    if key not in _HELP_CACHE:
        try:
            p = subprocess.run([trial_bin, "--help"], capture_output=True, text=True, timeout=60)
            _HELP_CACHE[key] = p.stdout + p.stderr
        except (OSError, subprocess.SubprocessError):
            _HELP_CACHE[key] = ""
    return flag in _HELP_CACHE[key]


def list_models(trial_bin: str, models: str | None = None, sets=()) -> list:
    """The model constants of the trial binary (`cutbox-trial --list-models`).

    With sets (KEY=VALUE overrides of the study), the listed values are
    replaced by the overrides (the binary lists the file's values)."""
    cmd = [trial_bin, "--list-models"] + (["--models", models] if models else [])
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    except OSError as e:
        raise StudyError(f"cannot run {trial_bin}: {e.strerror or e}") from e
    if p.returncode != 0:
        raise StudyError(f"{' '.join(cmd)} failed (exit {p.returncode}): {p.stderr.strip()[-500:]}")
    consts = parse_models_listing(p.stdout)
    over = dict(parse_set(s) for s in sets)
    for c in consts:
        if c.key in over:
            try:
                c.value = float(over[c.key])
            except ValueError:
                pass
    return consts


def parse_set(s: str):
    """KEY=VALUE -> (key, value); ValueError when malformed."""
    k, sep, v = s.partition("=")
    if not sep or not k.strip() or not v.strip():
        raise ValueError(f"--set wants KEY=VALUE, got {s!r}")
    return k.strip(), v.strip()


# ---------------------------------------------------------------- planning


@dataclass
class TrialSpec:
    study: str          # variant label ("main" for the main study)
    subject_index: int  # 1-based; passed as --subject
    position: int       # 1-based position in the subject's order
    mode: str
    shape: str          # label (L, B, S or the file's stem)
    shape_arg: str      # what --shape gets
    seed: int
    out_dir: str
    sets: tuple = ()

    @property
    def subject(self) -> str:
        return subject_label(self.subject_index)

    @property
    def name(self) -> str:
        return f"{self.subject}_{self.mode}_{self.shape}"


def shape_label(arg: str) -> str:
    return arg if arg in SHAPES else os.path.splitext(os.path.basename(arg))[0]


def plan_trials(study: str, out_dir: str, n_subjects: int, modes, shapes, seed: int, sets=()) -> tuple:
    """(list of TrialSpec in run order, order dict {subject label: ["M/S", ...]}).

    Run order: subject 1's trials in its order, then subject 2's, and so on."""
    labels = {shape_label(s): s for s in shapes}
    order = trial_order(n_subjects, modes, list(labels), seed)
    specs = []
    rec = {}
    for s in sorted(order):
        rec[subject_label(s)] = [f"{m}/{sh}" for m, sh in order[s]]
        for pos, (m, sh) in enumerate(order[s], 1):
            spec = TrialSpec(study, s, pos, m, sh, labels[sh], seed, "", tuple(sets))
            spec.out_dir = os.path.join(out_dir, "trials", spec.name)
            specs.append(spec)
    return specs, rec


# ---------------------------------------------------------------- running


@dataclass
class TrialRun:
    spec: TrialSpec
    exit_code: int | None = None
    wall_s: float = math.nan
    stderr: str = ""
    killed: bool = False
    error: str = ""
    stdout: str = ""


def trial_command(trial_bin: str, spec: TrialSpec, models=None, params=None, timeout_s=None,
                  trial_metrics: bool = False, trial_csv: bool = False) -> list:
    """The cutbox-trial command line of one trial. Without trial_metrics the
    binary is told --no-metrics: the study computes the metrics itself (from
    the trial's slave_state.bin; the binary would start a Python process for
    analyze_log). Without trial_csv, --no-csv: the study does not read
    trial.csv, and writing it is a quarter of the trial's CPU."""
    cmd = [trial_bin, "--mode", spec.mode, "--shape", spec.shape_arg, "--subject", str(spec.subject_index),
           "--out", spec.out_dir, "--seed", str(spec.seed)]
    if not trial_metrics:
        cmd.append("--no-metrics")
    if not trial_csv:
        cmd.append("--no-csv")
    if models:
        cmd += ["--models", models]
    if params:
        cmd += ["--params", params]
    if timeout_s is not None:
        cmd += ["--timeout-s", f"{timeout_s:g}"]
    for s in spec.sets:
        cmd += ["--set", s]
    return cmd


def _run_one(cmd: list, spec: TrialSpec, wall_timeout_s: float) -> TrialRun:
    r = TrialRun(spec)
    os.makedirs(spec.out_dir, exist_ok=True)
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=wall_timeout_s)
        r.exit_code = p.returncode
        r.stdout = p.stdout.decode("utf-8", "replace")
        r.stderr = p.stderr.decode("utf-8", "replace")
    except subprocess.TimeoutExpired as e:
        r.killed = True
        r.stdout = (e.stdout or b"").decode("utf-8", "replace")
        r.stderr = (e.stderr or b"").decode("utf-8", "replace")
        r.error = f"killed after {wall_timeout_s:g} s wall time"
    except OSError as e:
        r.error = f"cannot run {cmd[0]}: {e.strerror or e}"
    r.wall_s = time.monotonic() - t0
    try:
        with open(os.path.join(spec.out_dir, "run.txt"), "w") as f:
            f.write("$ " + " ".join(cmd) + f"\n# exit {r.exit_code}, {r.wall_s:.3f} s wall{', ' + r.error if r.error else ''}\n"
                    f"{r.stdout}{r.stderr}")
    except OSError:
        pass
    return r


class Progress:
    """`[ i/n] label outcome | elapsed, ETA`: one updating line on a tty, plain lines otherwise."""

    def __init__(self, total: int, stream=None, tty: bool | None = None, quiet: bool = False):
        self.total = total
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty() if tty is None else tty
        self.quiet = quiet
        self.t0 = time.monotonic()
        self.done = 0
        self._width = 0

    @staticmethod
    def _hms(s: float) -> str:
        if not math.isfinite(s):
            return "--:--"
        s = int(round(s))
        return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"

    def update(self, label: str, outcome: str) -> None:
        self.done += 1
        if self.quiet:
            return
        el = time.monotonic() - self.t0
        eta = el / self.done * (self.total - self.done)
        w = len(str(self.total))
        msg = f"[{self.done:{w}d}/{self.total}] {label} {outcome} | elapsed {self._hms(el)}, ETA {self._hms(eta)}"
        if self.tty:
            pad = max(0, self._width - len(msg))
            self._width = len(msg)
            self.stream.write("\r" + msg + " " * pad)
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and not self.quiet and 0 < self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def _read_json(path: str):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _meta_dicts(meta) -> list:
    """metrics.json and its nested metadata objects ("trial", "metadata")."""
    if not isinstance(meta, dict):
        return []
    return [meta] + [meta[k] for k in ("trial", "metadata") if isinstance(meta.get(k), dict)]


def _sim_seconds(meta: dict | None, trial_csv: str) -> float:
    """Simulated duration: sim_time_s of metrics.json or trial.json when it
    states one, else the span of t in trial.csv (NaN without one: analyze_trial
    then takes the span of the SLAVE_STATE samples, one cycle less)."""
    for d in _meta_dicts(meta):
        v = d.get("sim_time_s")
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    if trial_csv and os.path.exists(trial_csv):
        try:
            with open(trial_csv, "rb") as f:
                head = f.readline().decode().strip().split(",")
                first = f.readline().decode().strip().split(",")
                f.seek(0, os.SEEK_END)
                size = f.tell()
                f.seek(max(0, size - 4096))
                last = f.read().decode().strip().splitlines()[-1].split(",")
            if "t" in head and len(last) == len(head) == len(first):
                i = head.index("t")
                return float(last[i]) - float(first[i])
        except (OSError, ValueError, IndexError, UnicodeDecodeError):
            pass
    return math.nan


def _outcome(run: TrialRun, meta) -> tuple:
    """(outcome, message) from the run and the trial's metrics.json."""
    msg_lines = [ln for ln in run.stderr.strip().splitlines() if ln.strip()] or [
        ln for ln in run.stdout.strip().splitlines() if ln.strip()]
    msg = msg_lines[-1][:300] if msg_lines else ""
    if run.error:
        return ("killed" if run.killed else "not_run"), run.error
    declared = None
    for d in _meta_dicts(meta):
        if isinstance(d.get("outcome"), str):
            declared = d["outcome"]
            break
    if run.exit_code == 0:
        if declared and declared != OUTCOME_COMPLETED:
            return declared, f"exit 0 but metrics.json says {declared}"
        return OUTCOME_COMPLETED, msg
    if run.exit_code is not None and run.exit_code < 0:
        return "crashed", f"killed by signal {-run.exit_code}" + (f": {msg}" if msg else "")
    if declared and declared != OUTCOME_COMPLETED:
        outcome = declared
    else:
        outcome = EXIT_OUTCOMES.get(run.exit_code, "failed")
        if outcome == OUTCOME_COMPLETED:
            outcome = "failed"
    return outcome, f"exit {run.exit_code}" + (f": {msg}" if msg else "")


def analyze_trial(run: TrialRun, plots: bool, prune: bool) -> dict:
    """One trials.csv row from a finished run: outcome, metrics from the log."""
    from .canlog import SLAVE_STATE_BIN, DbcError, FrameFileError
    from .trial import ShapeError, TrialError, analyze_frames_bin, analyze_log, trial_plots

    spec = run.spec
    d = spec.out_dir
    # metrics.json when the binary ran its analysis, else trial.json (the run's
    # record: outcome, fault, simulated time; cutbox-trial writes it always)
    meta = _read_json(os.path.join(d, "metrics.json")) or _read_json(os.path.join(d, "trial.json"))
    outcome, message = _outcome(run, meta)
    row = {
        "study": spec.study, "subject": spec.subject, "subject_index": spec.subject_index, "position": spec.position,
        "mode": spec.mode, "shape": spec.shape, "seed": spec.seed, "outcome": outcome, "exit_code": run.exit_code,
        "wall_s": run.wall_s, "sim_s": _sim_seconds(meta, os.path.join(d, "trial.csv")), "analysis": "",
        "in_results": False, "n_samples": None, "n_contact": None, "trial_metrics_diff": None, "dir": d,
        "message": message,
    }
    for k in METRIC_NAMES:
        row[k] = math.nan
    log, shape = os.path.join(d, "trial.log"), os.path.join(d, "shape.csv")
    frames_bin = os.path.join(d, SLAVE_STATE_BIN)
    # The trial's own copy of its SLAVE_STATE frames when it wrote one (the same
    # frames as trial.log's, same decoder: the same metrics without parsing the
    # log's text; test_study_e2e proves it); else the log.
    src, analyze = (frames_bin, analyze_frames_bin) if os.path.exists(frames_bin) else (log, analyze_log)
    if os.path.exists(src) and os.path.exists(shape):
        try:
            try:
                r = analyze(src, shape, with_arrays=plots)
            except FrameFileError:
                if src == log or not os.path.exists(log):
                    raise
                # A frame file cut short (a trial killed while writing it): the
                # log is the record, and its reader copes with a cut last line.
                r = analyze_log(log, shape, with_arrays=plots)
            for k in METRIC_NAMES:
                row[k] = float(r[k])
            row["n_samples"] = r["info"]["n_samples"]
            row["n_contact"] = r["info"]["n_contact"]
            row["analysis"] = "ok"
            if not math.isfinite(row["sim_s"]):  # no trial.csv (--no-csv): the span of the SLAVE_STATE samples
                row["sim_s"] = r["info"]["t_span_s"]
            if isinstance(meta, dict) and all(isinstance(meta.get(k), (int, float)) for k in METRIC_NAMES):
                # the binary ran its own analysis (--trial-metrics): same definitions, must agree
                row["trial_metrics_diff"] = max(abs(float(meta[k]) - row[k]) for k in METRIC_NAMES)
            if plots:
                trial_plots(r, d)
        except OSError as e:
            row["analysis"] = f"unreadable: {e.strerror or e}"
        except (ShapeError, DbcError, TrialError, FrameFileError) as e:
            row["analysis"] = f"no trial: {e}"[:300]
        except Exception as e:  # noqa: BLE001 - one bad log must not end the study; recorded
            row["analysis"] = f"analysis error: {type(e).__name__}: {e}"[:300]
    else:
        row["analysis"] = "no log" if not os.path.exists(log) else "no shape.csv"
    if outcome == OUTCOME_COMPLETED and row["analysis"] != "ok":
        outcome = row["outcome"] = "no_metrics"
    row["in_results"] = outcome == OUTCOME_COMPLETED
    if prune:
        for name in ("trial.log", "trial.csv", SLAVE_STATE_BIN):
            try:
                os.remove(os.path.join(d, name))
            except OSError:
                pass
    return row


def run_trials(specs: list, trial_bin: str, jobs: int, models=None, params=None, timeout_s=None,
               wall_timeout_s: float = 900.0, plots_for=lambda spec: True, prune=False, progress: Progress | None = None,
               trial_metrics: bool = False, trial_csv: bool = False):
    """Runs every spec (at most `jobs` cutbox-trial processes at a time, in
    spec order) and analyses each finished trial in this thread. Returns the
    trials.csv rows in spec order."""
    rows = [None] * len(specs)
    done = []  # (index, TrialRun), filled by the workers
    cv = threading.Condition()

    def work(i, spec):
        try:
            r = _run_one(trial_command(trial_bin, spec, models, params, timeout_s, trial_metrics, trial_csv), spec,
                         wall_timeout_s)
        except Exception as e:  # noqa: BLE001 - recorded as the trial's outcome, never lost
            r = TrialRun(spec, error=f"runner error: {e}")
        with cv:
            done.append((i, r))
            cv.notify()

    ex = ThreadPoolExecutor(max_workers=max(1, jobs))
    not_run = 0
    try:
        for i, spec in enumerate(specs):
            ex.submit(work, i, spec)
        for _ in range(len(specs)):
            with cv:
                while not done:
                    cv.wait()
                i, r = done.pop(0)
            rows[i] = analyze_trial(r, plots_for(r.spec), prune)
            not_run = not_run + 1 if rows[i]["outcome"] == "not_run" else 0
            if not_run >= 3:
                raise StudyError(f"cannot run the trial binary ({rows[i]['message']}); stopped after "
                                 f"{sum(1 for x in rows if x)} of {len(specs)} trials")
            if progress:
                s = r.spec
                tag = f"{s.study + ' ' if s.study != 'main' else ''}{s.subject} {s.mode}/{s.shape}"
                progress.update(tag, rows[i]["outcome"] + ("" if rows[i]["outcome"] == OUTCOME_COMPLETED
                                                           else f" ({rows[i]['message'][:80]})"))
    except BaseException:
        # Ctrl-C or an error here: start no more trials, wait for the running ones
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
    return rows


# ---------------------------------------------------------------- outputs


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(v) else f"{v:.9g}"
    return str(v)


def _sorted_rows(rows: list, modes, shapes) -> list:
    mi = {m: i for i, m in enumerate(modes)}
    si = {s: i for i, s in enumerate(shapes)}
    return sorted(rows, key=lambda r: (r["subject_index"], mi.get(r["mode"], 99), si.get(r["shape"], 99)))


def write_results_csv(path: str, rows: list, modes, shapes) -> None:
    """One row per planned trial (subject, mode, shape order); empty metric
    cells for the trials that did not complete."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(RESULT_COLUMNS)
        for r in _sorted_rows(rows, modes, shapes):
            w.writerow([r["subject"], r["mode"], r["shape"]] +
                       [_cell(r[k]) if r["in_results"] else "" for k in METRIC_NAMES])


def write_trials_csv(path: str, rows: list) -> None:
    """Every trial in run order with its outcome (metrics as computed, also
    for trials left out of results.csv)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRIAL_COLUMNS)
        for r in rows:
            w.writerow([_cell(r.get(k)) for k in TRIAL_COLUMNS])


def _sha256(path: str) -> str | None:
    try:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        return h.hexdigest()
    except OSError:
        return None


def git_state(root: str | None = None) -> dict:
    """{commit, dirty, dirty_files} of the checkout (read-only git commands)."""
    root = root or repo_root()
    out = {"commit": None, "dirty": None, "dirty_files": None}
    try:
        c = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=20)
        if c.returncode == 0:
            out["commit"] = c.stdout.strip()
        s = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                           text=True, timeout=60)
        if s.returncode == 0:
            files = [ln[3:] for ln in s.stdout.splitlines() if ln.strip()]
            out["dirty"] = bool(files)
            out["dirty_files"] = len(files)
    except (OSError, subprocess.TimeoutExpired):
        pass
    return out


def params_info(trial_bin: str, params: str | None) -> dict:
    """The box's parameters of the trials: the source file (hash) and, with
    cutbox-param next to the trial binary, the schema hash and the image CRC
    (`cutbox-param show` of the compiled source, or of the defaults image
    config/default.cbp of that build when the trials use the schema defaults)."""
    import tempfile

    out = {"file": os.path.abspath(params) if params else None, "sha256": _sha256(params) if params else None,
           "used": f"source {params}" if params else "schema defaults"}
    tool = os.path.join(os.path.dirname(trial_bin), "cutbox-param")
    if not os.access(tool, os.X_OK):
        out["note"] = f"no cutbox-param next to {trial_bin}: schema hash not recorded"
        return out
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if params:
                image = os.path.join(tmp, "params.cbp")
                c = subprocess.run([tool, "compile", params, "-o", image], capture_output=True, text=True, timeout=60)
                if c.returncode != 0:
                    out["note"] = f"cutbox-param compile failed: {c.stderr.strip()[-200:]}"
                    return out
            else:
                built = os.path.join(os.path.dirname(os.path.dirname(trial_bin)), "config", "default.cbp")
                image = built if os.path.isfile(built) else os.path.join(data_dir_of(trial_bin), "config",
                                                                              "default.cbp")  # an install
                if not os.path.isfile(image):
                    out["note"] = f"no {image}: schema hash not recorded"
                    return out
                out["image"] = image
            p = subprocess.run([tool, "show", image], capture_output=True, text=True, timeout=60)
        for line in p.stdout.splitlines():
            parts = line.split()
            if len(parts) >= 3 and parts[0] == "schema" and parts[1] == "hash":
                out["schema_hash"] = parts[2].rstrip(",")
            elif len(parts) >= 2 and parts[0] == "crc32":
                out["image_crc32"] = parts[1]
            elif len(parts) >= 2 and parts[0] == "values":
                out["values"] = " ".join(parts[1:])
    except (OSError, subprocess.TimeoutExpired) as e:
        out["note"] = f"cutbox-param failed: {e}"
    return out


def versions() -> dict:
    import matplotlib
    import scipy
    import statsmodels

    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "pandas": pd.__version__, "statsmodels": statsmodels.__version__, "matplotlib": matplotlib.__version__,
            "platform": platform.platform()}


_META_SKIP = {"outcome", "wall_s", "sim_time_s", "sim_s", "duration_s", "t_end_s", "subject", "mode", "shape", "seed",
              "out", "out_dir", "log", "trial_log"}


def common_trial_metadata(rows: list) -> dict:
    """Metadata of the trials' metrics.json files that is the same in every
    trial (parameter image hash, schema hash, build, ...): {key: value}."""
    common = None
    for r in rows:
        meta = _read_json(os.path.join(r["dir"], "metrics.json"))
        if not isinstance(meta, dict):
            continue
        flat = {}
        for k, v in meta.items():
            if k in METRIC_NAMES or k in _META_SKIP:
                continue
            if isinstance(v, dict):
                for k2, v2 in v.items():
                    if k2 not in _META_SKIP and not isinstance(v2, (dict, list)):
                        flat[f"{k}.{k2}"] = v2
            elif not isinstance(v, list):
                flat[k] = v
        common = flat if common is None else {k: v for k, v in common.items() if flat.get(k) == v}
    return common or {}


def table1_comparison(analyses: dict) -> list:
    """Per metric: the paper's significant mode pairs (Table I) and ours.

    A paper pair is found here when this study has the same pair significant
    as a main effect, or as a simple effect (within a shape): a main-effect
    pair of the paper counts as found in the shapes where ours is
    significant, a simple-effect pair of the paper when ours is significant
    in that shape or as a main effect. (Which post hoc is run follows each
    study's own interaction test, as in the paper.)"""
    out = []
    for metric in METRIC_NAMES:
        a = analyses.get(metric, {})
        ours = []  # (a, b, within or None, "lo<hi")
        for r in a.get("posthoc", []):
            if r.get("factor") == "mode" and r.get("significant"):
                lo, hi = (r["a"], r["b"]) if r["mean_diff"] < 0 else (r["b"], r["a"])
                ours.append((r["a"], r["b"], r["within"], f"{lo}<{hi}"))
        found = []
        for p in PAPER_MODE_PAIRS[metric]:
            pair, shape = frozenset(p[:2]), (p[2] if len(p) > 2 else None)
            main = [o for o in ours if frozenset(o[:2]) == pair and o[2] is None]
            simple = [o for o in ours if frozenset(o[:2]) == pair and o[2] is not None]
            if main:
                where = "main effect"
            elif shape is None and simple:
                where = "within " + ",".join(o[2] for o in simple)
            elif shape is not None and any(o[2] == shape for o in simple):
                where = f"within {shape}"
            else:
                where = None
            direction = ",".join(sorted({o[3] for o in main + simple if shape is None or o[2] in (None, shape)}))
            found.append({"pair": p, "found": where, "direction": direction})
        def in_paper(o):
            for p in PAPER_MODE_PAIRS[metric]:
                if frozenset(p[:2]) == frozenset(o[:2]) and (len(p) == 2 or o[2] in (None, p[2])):
                    return True
            return False

        extra = [o for o in ours if not in_paper(o)]
        out.append({"metric": metric, "kind": a.get("posthoc_kind"), "paper": PAPER_MODE_PAIRS[metric], "ours": ours,
                    "paper_found": found, "ours_only": extra})
    return out


def _pair_txt(a, b, within=None):
    a, b = sorted((a, b), key=lambda m: MODES.index(m) if m in MODES else 9)
    return f"{a}/{within} vs {b}/{within}" if within else f"{a} vs {b}"


def table1_markdown(rows: list) -> str:
    lines = ["| metric | paper's significant mode pairs (Table I) | found here? | significant here, not in the paper | "
             "post hoc here |", "|---|---|---|---|---|"]
    for r in rows:
        paper = ", ".join(_pair_txt(*p) for p in r["paper"]) or "none"
        found = "; ".join(f"{_pair_txt(*f['pair'])}: " + (f"yes ({f['found']}; {f['direction']})" if f["found"] else "no")
                          for f in r["paper_found"]) or "-"
        extra = ", ".join(f"{_pair_txt(o[0], o[1], o[2])} ({o[3]})" for o in r["ours_only"]) or "none"
        lines.append(f"| {r['metric']} | {paper} | {found} | {extra} | {r['kind'] or 'no ANOVA'} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- study


@dataclass
class StudyConfig:
    out_dir: str
    subjects: int
    seed: int = 1
    jobs: int = 2
    trial_bin: str = ""
    models: str | None = None
    params: str | None = None
    sets: tuple = ()
    modes: tuple = MODES
    shapes: tuple = SHAPES
    timeout_s: float | None = None
    wall_timeout_s: float = 900.0
    trial_plots: str = "none"  # all | first (subject 1) | none
    prune_logs: bool = False
    alpha: float = 0.05
    trial_metrics: bool = False  # let cutbox-trial write metrics.json too (cross-check; slower)
    trial_csv: bool = False  # let cutbox-trial write trial.csv (the study does not read it; slower)
    snapshot_of: dict | None = None  # originals when trial_bin/models are snapshot copies
    study: str = "main"
    argv: list = field(default_factory=list)


_OWN_DIRS = ("trials", "sensitivity", "inputs")
_OWN_FILES = ("results.csv", "trials.csv", "summary.csv", "summary.md", "anova.md", "anova.json", "claims.md",
              "fig4.png", "report.md", "manifest.json", "table1.md", "sensitivity.md", "sensitivity.json")


def prepare_out_dir(out_dir: str) -> None:
    """Creates out_dir; removes what an earlier study wrote there: its own
    files and its trials/ and sensitivity/ directories, only when its
    manifest.json says cutbox-study wrote them (StudyError otherwise)."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise StudyError(f"--out {out_dir} exists and is not a directory")
    os.makedirs(out_dir, exist_ok=True)
    subs = [os.path.join(out_dir, s) for s in _OWN_DIRS if os.path.isdir(os.path.join(out_dir, s))]
    if subs:
        m = _read_json(os.path.join(out_dir, "manifest.json"))
        if not (isinstance(m, dict) and m.get("tool") == "cutbox-study"):
            raise StudyError(f"--out {out_dir} holds {os.path.basename(subs[0])}/ but no cutbox-study manifest.json: "
                             "not removing it; choose another --out")
        for p in subs:
            shutil.rmtree(p)
    for name in _OWN_FILES:
        p = os.path.join(out_dir, name)
        if os.path.isfile(p):
            os.remove(p)


def _analyse_and_report(cfg, paths, n_ok, mode_lv, shape_lv, report, rows, outcomes, wall_s):
    from .report import json_safe, load_results, paper_claims, write_report
    from .stats import analyze_metric

    out = cfg.out_dir
    analyses, claims, t1 = {}, [], []
    if n_ok:
        df = load_results(paths["results_csv"])
        lv = {"mode": [m for m in mode_lv], "shape": shape_lv}
        analyses = {m: analyze_metric(df, m, "subject", ("mode", "shape"), cfg.alpha, lv) for m in METRIC_NAMES}
        claims = paper_claims(df, analyses, cfg.alpha) if set(MODES) <= set(mode_lv) else []
        t1 = table1_comparison(analyses)
    if report and n_ok:
        paths.update(write_report(paths["results_csv"], out, cfg.alpha))
        paths["table1_md"] = os.path.join(out, "table1.md")
        with open(paths["table1_md"], "w") as f:
            f.write(table1_markdown(t1))
        _write_study_report(cfg, rows, outcomes, paths, t1, wall_s)
    elif n_ok:
        # sensitivity variants: the numbers only (anova.json), no figures
        paths["anova_json"] = os.path.join(out, "anova.json")
        with open(paths["anova_json"], "w") as f:
            json.dump(json_safe({"alpha": cfg.alpha, "metrics": analyses, "claims": claims}), f, indent=1)
    return analyses, claims, t1


def snapshot_inputs(cfg: StudyConfig, snap_dir: str) -> dict:
    """Copies the trial binary and the models file into snap_dir and points
    cfg at the copies, so that every trial of the study runs the same binary
    with the same constants even when the build or config/models.toml
    changes while it runs. Returns {"trial_bin": original, "models": original}."""
    orig = {"trial_bin": cfg.trial_bin, "models": None, "models_given": bool(cfg.models)}
    man = os.path.join(os.path.dirname(os.path.abspath(snap_dir)), "manifest.json")
    if not os.path.exists(man):  # marks the directory as cutbox-study's until the real manifest is written
        with open(man, "w") as f:
            json.dump({"tool": "cutbox-study", "status": "running"}, f)
    models = cfg.models or os.environ.get("CUTBOX_MODELS") or os.path.join(repo_root(), "config", "models.toml")
    if os.path.isdir(snap_dir):
        shutil.rmtree(snap_dir)
    os.makedirs(snap_dir)
    b = os.path.join(snap_dir, os.path.basename(cfg.trial_bin))
    shutil.copy2(cfg.trial_bin, b)
    # The copy finds its data (the analysis it runs) where the original does:
    # <prefix>/share/cutbox beside the original's bin/ (rtos_shim/data_dir.h).
    data = data_dir_of(cfg.trial_bin)
    if not os.environ.get("CUTBOX_DATA_DIR") and os.path.isdir(data):
        os.environ["CUTBOX_DATA_DIR"] = data
    cfg.trial_bin = b
    if os.path.isfile(models):
        orig["models"] = os.path.abspath(models)
        m = os.path.join(snap_dir, "models" + os.path.splitext(models)[1])
        shutil.copy2(models, m)
        cfg.models = m
    cfg.snapshot_of = orig
    return orig


def finish_study(cfg: StudyConfig, rows: list, order: dict, constants: list, started: float, wall_s: float,
                 report: bool = True) -> dict:
    """Writes results.csv, trials.csv, the report files and manifest.json.
    StudyError (after writing the data and the manifest) when the statistics
    or the report fail."""
    from .report import json_safe

    out = cfg.out_dir
    mode_lv = list(cfg.modes)
    shape_lv = [shape_label(s) for s in cfg.shapes]
    paths = {"results_csv": os.path.join(out, "results.csv"), "trials_csv": os.path.join(out, "trials.csv"),
             "manifest_json": os.path.join(out, "manifest.json")}
    write_results_csv(paths["results_csv"], rows, mode_lv, shape_lv)
    write_trials_csv(paths["trials_csv"], rows)
    outcomes = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    n_ok = outcomes.get(OUTCOME_COMPLETED, 0)
    analyses, claims, t1 = {}, [], []
    report_error = None
    try:
        analyses, claims, t1 = _analyse_and_report(cfg, paths, n_ok, mode_lv, shape_lv, report, rows, outcomes, wall_s)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as e:
        # keep the data: results.csv and trials.csv are written; the manifest records the failure
        report_error = f"{type(e).__name__}: {e}"
    models_file = cfg.models or os.environ.get("CUTBOX_MODELS") or os.path.join(repo_root(), "config", "models.toml")
    models_file = models_file if os.path.isfile(models_file) else None
    sims = [r["sim_s"] for r in rows if r["outcome"] == OUTCOME_COMPLETED and math.isfinite(r["sim_s"])]
    walls = [r["wall_s"] for r in rows if r["outcome"] == OUTCOME_COMPLETED and math.isfinite(r["sim_s"])]
    manifest = {
        "tool": "cutbox-study",
        "study": cfg.study,
        "argv": cfg.argv,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "wall_time_s": wall_s,
        "git": git_state(),
        "seed": cfg.seed,
        "subjects": cfg.subjects,
        "modes": mode_lv,
        "shapes": {shape_label(s): s for s in cfg.shapes},
        "jobs": cfg.jobs,
        "order": order,
        "trial_bin": {"path": (cfg.snapshot_of or {}).get("trial_bin") or cfg.trial_bin, "sha256": _sha256(cfg.trial_bin),
                      "run_as": cfg.trial_bin},
        "trial_timeout_s": cfg.timeout_s,
        "models": {
            "file": (cfg.snapshot_of or {}).get("models") or (os.path.abspath(models_file) if models_file else None),
            "run_as": os.path.abspath(models_file) if models_file else None,
            "sha256": _sha256(models_file) if models_file else None,
            "given": cfg.snapshot_of["models_given"] if cfg.snapshot_of else bool(cfg.models),
            "overrides": list(cfg.sets),
            "constants": [{"key": c.key, "value": c.value, "unit": c.unit, "sensitivity": c.sensitivity}
                          for c in constants],
        },
        "params": params_info((cfg.snapshot_of or {}).get("trial_bin") or cfg.trial_bin, cfg.params),
        "trial_metadata_common": common_trial_metadata(rows),
        "dbc": {"path": _dbc(), "sha256": _sha256(_dbc())},
        "metrics": "in-process: cutbox_analysis.trial.analyze_frames_bin of each trial's slave_state.bin (the "
                   "SLAVE_STATE frames of its trial.log; analyze_log of trial.log when there is none), "
                   "docs/analysis.md",
        "incomplete_trials": "kept in results.csv with empty metric cells; listwise out of the ANOVA of each metric",
        "outcomes": outcomes,
        "simulated_s_total": float(sum(sims)) if sims else None,
        "trial_wall_s_total": float(sum(walls)) if walls else None,
        "speed_x_real_time": (float(sum(sims) / sum(walls)) if sims and sum(walls) > 0 else None),
        "versions": versions(),
        "files": {k: os.path.relpath(v, out) for k, v in paths.items()},
        "report_error": report_error,
    }
    with open(paths["manifest_json"], "w") as f:
        json.dump(json_safe(manifest), f, indent=1)
        f.write("\n")
    if report_error:
        raise StudyError(f"statistics/report failed ({report_error}); results.csv, trials.csv and manifest.json "
                         f"in {out} are complete")
    return {"paths": paths, "rows": rows, "analyses": analyses, "claims": claims, "table1": t1,
            "outcomes": outcomes, "manifest": manifest}


def _dbc() -> str:
    from .trial import default_dbc_path

    return default_dbc_path()


def _write_study_report(cfg, rows, outcomes, paths, t1, wall_s):
    """report.md: the study header, outcomes, report.write_report's page, Table I, trial plots."""
    with open(paths["report_md"]) as f:
        body = f.read()
    body = body.split("\n", 1)[1] if body.startswith("# ") else body
    bad = [r for r in rows if r["outcome"] != OUTCOME_COMPLETED]
    lines = [
        "# cutbox simulated study",
        "",
        f"{cfg.subjects} simulated subjects x modes {', '.join(cfg.modes)} x shapes "
        f"{', '.join(shape_label(s) for s in cfg.shapes)}; seed {cfg.seed}; trial binary `{cfg.trial_bin}`"
        + (f"; overrides {', '.join(cfg.sets)}" if cfg.sets else "") + f"; wall time {wall_s:.1f} s.",
        "Order per subject, model constants, commit and hashes: `manifest.json`. Every trial: `trials.csv`.",
        "",
        "Outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) + ".",
    ]
    if bad:
        lines.append("")
        lines.append("Trials that did not complete (empty metric cells in results.csv; a subject with such a trial "
                     "is left out of that metric's ANOVA):")
        lines.append("")
        for r in bad:
            lines.append(f"- {r['subject']} {r['mode']}/{r['shape']}: {r['outcome']} ({r['message'] or r['analysis']})")
    lines.append(body)
    lines.append("## Post-hoc pairs of the mode vs the paper's Table I\n")
    lines.append(table1_markdown(t1))
    plotted = [r for r in rows if os.path.exists(os.path.join(r["dir"], "trial_path.png"))]
    if plotted:
        lines.append("## Trial plots\n")
        lines.append("Target vs cut path (`trial_path.png`) and lateral force over time (`lateral_force.png`) per trial:\n")
        for r in plotted:
            rel = os.path.relpath(r["dir"], cfg.out_dir)
            lines.append(f"- {r['subject']} {r['mode']}/{r['shape']}: [path]({rel}/trial_path.png), "
                         f"[lateral force]({rel}/lateral_force.png)")
        lines.append("")
    with open(paths["report_md"], "w") as f:
        f.write("\n".join(lines) + "\n")


def run_study(cfg: StudyConfig, progress_stream=None, tty=None, quiet=False, constants=None, prepare=True) -> dict:
    """Plans, runs and reports one study (see the module doc). prepare=False:
    the caller has prepared cfg.out_dir (and maybe snapshot_inputs)."""
    cfg.trial_bin = check_trial_bin(cfg.trial_bin or default_trial_bin())
    if prepare:
        prepare_out_dir(cfg.out_dir)
    if constants is None:
        constants = list_models(cfg.trial_bin, cfg.models, cfg.sets)
    started = time.time()
    t0 = time.monotonic()
    specs, order = plan_trials(cfg.study, cfg.out_dir, cfg.subjects, cfg.modes, cfg.shapes, cfg.seed, cfg.sets)
    prog = Progress(len(specs), progress_stream, tty, quiet)
    plots_for = {"all": lambda s: True, "first": lambda s: s.subject_index == 1, "none": lambda s: False}[cfg.trial_plots]
    csv = cfg.trial_csv or not trial_bin_has_flag(cfg.trial_bin, "--no-csv")
    try:
        rows = run_trials(specs, cfg.trial_bin, cfg.jobs, cfg.models, cfg.params, cfg.timeout_s, cfg.wall_timeout_s,
                          plots_for, cfg.prune_logs, prog, cfg.trial_metrics, csv)
    finally:
        prog.close()
    return finish_study(cfg, rows, order, constants, started, time.monotonic() - t0)


# ---------------------------------------------------------------- sensitivity


def _fmt_value(v: float) -> str:
    return f"{v:.9g}"


def sensitivity_variants(constants: list, fraction: float = 0.5, keys=None) -> list:
    """[(label, key, direction, value)] for every constant with sensitivity=1
    (or every key in keys): value x (1 - fraction) and x (1 + fraction)."""
    chosen = [c for c in constants if (c.key in keys if keys else c.sensitivity)]
    if keys:
        missing = sorted(set(keys) - {c.key for c in constants})
        if missing:
            raise StudyError(f"--sensitivity-keys: not model constants: {', '.join(missing)}")
    pct = int(round(fraction * 100))
    out = []
    for c in chosen:
        for sign, tag in ((-1, f"-{pct}%"), (1, f"+{pct}%")):
            v = c.value * (1 + sign * fraction)
            safe = c.key.replace("/", "_")
            out.append({"label": f"{safe}_{'m' if sign < 0 else 'p'}{pct}", "key": c.key, "direction": tag,
                        "base": c.value, "value": v, "unit": c.unit, "set": f"{c.key}={_fmt_value(v)}"})
    return out


def mode_ranking(df: pd.DataFrame, metric: str, modes=MODES) -> list:
    """Modes sorted by their mean over all completed trials (lowest first)."""
    means = {}
    for m in modes:
        v = pd.to_numeric(df.loc[df["mode"] == m, metric], errors="coerce").to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        if len(v):
            means[m] = float(v.mean())
    return sorted(means, key=lambda m: means[m]), means


def _sig_mode_pairs(analysis: dict) -> set:
    """{(lower mode, higher mode, within)} of the significant post-hoc mode pairs."""
    out = set()
    for r in (analysis or {}).get("posthoc", []):
        if r.get("factor") == "mode" and r.get("significant"):
            lo, hi = (r["a"], r["b"]) if r["mean_diff"] < 0 else (r["b"], r["a"])
            out.add((lo, hi, r["within"]))
    return out


def _mode_p(analysis):
    """p used for the mode effect (GG-corrected when sphericity is violated), or None."""
    for e in (analysis or {}).get("effects", []):
        if e["effect"] == "mode":
            return e["p_used"]
    return None


def compare_rankings(base_df, var_df, base_analyses=None, var_analyses=None, modes=MODES) -> dict:
    """Per metric: does the variant's ranking of the modes hold vs the baseline?

    holds:      the order of the mode means is the same (full order);
    best_holds: the same mode is lowest;
    reversed:   baseline significant mode pairs (post hoc, Bonferroni) whose
                direction the variant's means reverse (whatever the variant's
                own significance); lost: baseline significant pairs that are no
                longer significant in the variant (same direction).
    """
    out = {}
    for metric in METRIC_NAMES:
        bo, bm = mode_ranking(base_df, metric, modes)
        vo, vm = mode_ranking(var_df, metric, modes)
        base_sig = _sig_mode_pairs((base_analyses or {}).get(metric))
        var_sig = _sig_mode_pairs((var_analyses or {}).get(metric))
        reversed_, lost = [], []
        for lo, hi, within in sorted(base_sig, key=str):
            if within is None:
                vlo, vhi = vm.get(lo, math.nan), vm.get(hi, math.nan)
            else:
                d = var_df[var_df["shape"] == within]
                vlo = pd.to_numeric(d.loc[d["mode"] == lo, metric], errors="coerce").mean()
                vhi = pd.to_numeric(d.loc[d["mode"] == hi, metric], errors="coerce").mean()
            tag = f"{lo}<{hi}" + (f"/{within}" if within else "")
            # still significant: the same pair, as a main effect or a simple
            # effect (the post-hoc kind follows each run's interaction test)
            kept = (lo, hi, None) in var_sig or (lo, hi, within) in var_sig or (
                within is None and any(p[:2] == (lo, hi) for p in var_sig))
            if math.isfinite(vlo) and math.isfinite(vhi) and vlo > vhi:
                reversed_.append(tag)
            elif var_analyses is not None and not kept:
                lost.append(tag)
        complete = len(vo) == len(bo) == len(modes)
        out[metric] = {
            "baseline_mode_p": _mode_p((base_analyses or {}).get(metric)),
            "variant_mode_p": _mode_p((var_analyses or {}).get(metric)),
            "baseline": "<".join(bo), "variant": "<".join(vo), "baseline_means": bm, "variant_means": vm,
            "holds": bool(complete and vo == bo), "best_holds": bool(complete and vo[:1] == bo[:1]),
            "reversed_sig_pairs": reversed_, "lost_sig_pairs": lost,
        }
    return out


def _variant_df(rows: list) -> pd.DataFrame:
    recs = [{"subject": r["subject"], "mode": r["mode"], "shape": r["shape"],
             **{k: (r[k] if r["in_results"] else math.nan) for k in METRIC_NAMES}} for r in rows]
    return pd.DataFrame(recs, columns=RESULT_COLUMNS)


def _p_tag(p, alpha):
    """' (n.s.)' when the mode effect is not significant, ' (no ANOVA)' when there is none."""
    if p is None or not (isinstance(p, float) and math.isfinite(p)):
        return " (no ANOVA)"
    return "" if p < alpha else " (n.s.)"


def sensitivity_markdown(result: dict) -> str:
    base = result["baseline"]
    lines = [
        "# Sensitivity of the mode ranking to the model constants",
        "",
        f"Each main model constant (sensitivity = 1 in `cutbox-trial --list-models`) at "
        f"-{result['percent']} % and +{result['percent']} % of its value (`--set KEY=VALUE`), "
        f"{result['subjects']} subjects, seed {result['seed']} (the same subjects and noise as the baseline). "
        "A cell says **holds** when the order of the mode means (all shapes) is the baseline's, else the new "
        "order (lowest first); (n.s.): the mode effect of that run's RM ANOVA is not significant (the order of its means "
        "is then noise); `!` marks a reversed baseline-significant post-hoc pair, `~` a baseline-significant "
        "pair no longer significant. Outcomes other than completed are counted in the last column.",
        "",
        "| constant | change | value | " + " | ".join(METRIC_NAMES) + " | not completed |",
        "|---|---|---|" + "---|" * len(METRIC_NAMES) + "---|",
        "| baseline | - | - | " + " | ".join(base["ranking"][m] + _p_tag(base["mode_p"].get(m), result["alpha"])
                                             for m in METRIC_NAMES)
        + f" | {base['not_completed']} |",
    ]
    for v in result["variants"]:
        cells = []
        for m in METRIC_NAMES:
            c = v["comparison"][m]
            txt = ("**holds**" if c["holds"] else (c["variant"] or "-")) + _p_tag(c["variant_mode_p"], result["alpha"])
            if c["reversed_sig_pairs"]:
                txt += " !" + ",".join(c["reversed_sig_pairs"])
            if c["lost_sig_pairs"]:
                txt += " ~" + ",".join(c["lost_sig_pairs"])
            cells.append(txt)
        lines.append(f"| {v['key']} | {v['direction']} | {v['value']:.6g} {v['unit']} | " + " | ".join(cells)
                     + f" | {v['not_completed']} |")
    lines += ["", "Per metric, the number of variants whose ranking holds:", ""]
    n = len(result["variants"])
    for m in METRIC_NAMES:
        k = sum(1 for v in result["variants"] if v["comparison"][m]["holds"])
        kb = sum(1 for v in result["variants"] if v["comparison"][m]["best_holds"])
        lines.append(f"- {m}: full order holds in {k}/{n}, lowest mode holds in {kb}/{n}")
    if result.get("paper_claims"):
        lines += ["", "The paper's claims (report.paper_claims) per run:", "",
                  "| run | " + " | ".join(c["metric"] for c in result["baseline"]["claims"]) + " |",
                  "|---|" + "---|" * len(result["baseline"]["claims"]),
                  "| baseline | " + " | ".join(c["verdict"] for c in result["baseline"]["claims"]) + " |"]
        for v in result["variants"]:
            cells = [c["verdict"] for c in v["claims"]] or ["-"] * len(result["baseline"]["claims"])
            lines.append(f"| {v['key']} {v['direction']} | " + " | ".join(cells) + " |")
    lines += ["", f"Wall time {result['wall_time_s']:.1f} s for {result['trials']} trials."]
    return "\n".join(lines) + "\n"


def write_sensitivity(out_dir: str, result: dict) -> dict:
    from .report import json_safe

    p_md = os.path.join(out_dir, "sensitivity.md")
    p_js = os.path.join(out_dir, "sensitivity.json")
    with open(p_md, "w") as f:
        f.write(sensitivity_markdown(result))
    with open(p_js, "w") as f:
        json.dump(json_safe(result), f, indent=1)
        f.write("\n")
    return {"sensitivity_md": p_md, "sensitivity_json": p_js}


def run_sensitivity(cfg: StudyConfig, subjects: int, fraction: float = 0.5, keys=None, baseline_rows=None,
                    progress_stream=None, tty=None, quiet=False, constants=None) -> dict:
    """Baseline plus every variant of sensitivity_variants, `subjects`
    subjects each, all trials through one pool of cfg.jobs processes. Each
    variant is a study directory under OUT/sensitivity/ (metrics and ANOVA,
    no figures; logs pruned). baseline_rows: the main study's rows when it
    has the same subjects, seed and settings (then it is not rerun)."""
    cfg.trial_bin = check_trial_bin(cfg.trial_bin or default_trial_bin())
    if constants is None:
        constants = list_models(cfg.trial_bin, cfg.models, cfg.sets)
    variants = sensitivity_variants(constants, fraction, keys)
    if not variants:
        raise StudyError("no model constant has sensitivity=1 in --list-models (nothing to vary)")
    base_keys = {parse_set(s)[0] for s in cfg.sets}
    clash = sorted(base_keys & {v["key"] for v in variants})
    if clash:
        raise StudyError(f"--set fixes constants the sensitivity varies: {', '.join(clash)}")
    root = os.path.join(cfg.out_dir, "sensitivity")
    os.makedirs(cfg.out_dir, exist_ok=True)
    if os.path.isdir(root):
        ours = _read_json(os.path.join(cfg.out_dir, "sensitivity.json")) is not None or os.path.isfile(
            os.path.join(root, "baseline", "manifest.json")) or not os.listdir(root)
        if not ours:
            raise StudyError(f"{root} exists but is not from a cutbox-study sensitivity run: not removing it")
        shutil.rmtree(root)
    for name in ("sensitivity.md", "sensitivity.json"):
        if os.path.isfile(os.path.join(cfg.out_dir, name)):
            os.remove(os.path.join(cfg.out_dir, name))
    os.makedirs(root)
    t0 = time.monotonic()
    started = time.time()
    runs = ([] if baseline_rows is not None else [{"label": "baseline", "key": None, "set": None}]) + variants
    all_specs, groups = [], []
    for v in runs:
        d = os.path.join(root, v["label"])
        os.makedirs(d, exist_ok=True)
        sets = tuple(cfg.sets) + ((v["set"],) if v["set"] else ())
        specs, order = plan_trials(v["label"], d, subjects, cfg.modes, cfg.shapes, cfg.seed, sets)
        groups.append((v, d, sets, order, len(all_specs), len(specs)))
        all_specs += specs
    prog = Progress(len(all_specs), progress_stream, tty, quiet)
    try:
        rows = run_trials(all_specs, cfg.trial_bin, cfg.jobs, cfg.models, cfg.params, cfg.timeout_s,
                          cfg.wall_timeout_s, lambda s: False, True, prog, cfg.trial_metrics,
                          cfg.trial_csv or not trial_bin_has_flag(cfg.trial_bin, "--no-csv"))
    finally:
        prog.close()
    wall = time.monotonic() - t0
    per = []
    for v, d, sets, order, start, n in groups:
        rs = rows[start:start + n]
        vcfg = StudyConfig(**{**cfg.__dict__, "out_dir": d, "subjects": subjects, "sets": sets, "study": v["label"],
                              "trial_plots": "none", "prune_logs": True})
        fin = finish_study(vcfg, rs, order, constants, started, wall, report=False)
        per.append((v, rs, _variant_df(rs), fin["analyses"], fin["claims"]))
    if baseline_rows is not None:
        from .report import paper_claims
        from .stats import analyze_metric

        lv = {"mode": list(cfg.modes), "shape": [shape_label(s) for s in cfg.shapes]}
        bdf = _variant_df(baseline_rows)
        ban = {m: analyze_metric(bdf, m, "subject", ("mode", "shape"), cfg.alpha, lv) for m in METRIC_NAMES}
        bcl = paper_claims(bdf, ban, cfg.alpha) if set(MODES) <= set(cfg.modes) else []
        base_rows = baseline_rows
    else:
        _, base_rows, bdf, ban, bcl = per[0]
        per = per[1:]
    result = {
        "subjects": subjects, "seed": cfg.seed, "alpha": cfg.alpha, "percent": int(round(fraction * 100)), "fraction": fraction,
        "modes": list(cfg.modes), "trials": len(all_specs), "wall_time_s": wall,
        "baseline": {"ranking": {m: "<".join(mode_ranking(bdf, m, cfg.modes)[0]) for m in METRIC_NAMES},
                     "means": {m: mode_ranking(bdf, m, cfg.modes)[1] for m in METRIC_NAMES},
                     "mode_p": {m: _mode_p(ban.get(m)) for m in METRIC_NAMES},
                     "claims": bcl, "not_completed": sum(1 for r in base_rows if not r["in_results"]),
                     "reused_main_study": baseline_rows is not None},
        "variants": [],
        "paper_claims": bool(bcl),
    }
    for v, rs, vdf, van, vcl in per:
        result["variants"].append({
            "label": v["label"], "key": v["key"], "direction": v["direction"], "base": v["base"], "value": v["value"],
            "unit": v["unit"], "set": v["set"], "comparison": compare_rankings(bdf, vdf, ban, van, cfg.modes),
            "claims": vcl, "not_completed": sum(1 for r in rs if not r["in_results"]),
            "outcomes": {o: sum(1 for r in rs if r["outcome"] == o) for o in sorted({r["outcome"] for r in rs})},
        })
    result["paths"] = write_sensitivity(cfg.out_dir, result)
    return result
