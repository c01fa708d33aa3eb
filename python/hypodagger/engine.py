"""The Rust engines from Python. Each call writes the folder the command
line writes — ``hypodagger table``, ``dagger``, ``sweep``, ``report`` —
with the same bytes, and returns its JSON as plain Python data. They run
without the GIL and show the same progress; Ctrl-C stops them at their next
safe point (the DAgger loop after its running rounds, checkpointed; a sweep
before its next job) with ``KeyboardInterrupt``, the folder left as the
CLI leaves an interrupted run: run the same call again (``resume=True``
for ``dagger``) to continue."""

from __future__ import annotations

import json
import os
from typing import Any

from . import _hypodagger
from .envs import _config


def _read_json(path: str) -> Any:
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def _frame(rows: list) -> Any:
    """``rows`` as a pandas DataFrame when pandas is installed, else as is."""
    try:
        import pandas
    except ImportError:
        return rows
    return pandas.DataFrame(rows)


def table(config: Any = None, out=None, env: str = "minesweeper", **overrides: Any) -> dict:
    """Play the table of a config (a path, a dict of its tables, or None for
    ``env``'s embedded default — what ``cargo run`` plays; keyword arguments
    override tables) into ``out`` (default ``runs/out/<name>``, as the CLI),
    and return its ``table.json``. With pandas installed, ``"frame"`` holds
    its rows as a DataFrame. Bad input is a ``ValueError`` with the CLI's
    message, before anything is written."""
    base = None
    if config is None:
        text, origin = None, f"the embedded default {env} config"
        over = json.dumps(overrides) if overrides else None
    else:
        text, over, origin = _config(config, overrides)
        if isinstance(config, (str, os.PathLike)):
            base = os.path.dirname(os.fspath(config)) or "."
    dir_ = _hypodagger.run_table(None if out is None else os.fspath(out), env, text, over, base, origin)
    result = _read_json(os.path.join(dir_, "table.json"))
    if isinstance(result, dict) and isinstance(result.get("rows"), list):
        frame = _frame(result["rows"])
        if frame is not result["rows"]:
            result["frame"] = frame
    return result


def dagger(out, config: Any = None, resume: bool = False, threads: int | None = None, **overrides: Any) -> dict:
    """Run the DAgger config (a path, a dict of its tables, or None for the
    embedded default; keyword arguments override tables) into the run folder
    ``out``, as ``hypodagger dagger --config … --out …`` does, and return
    its ``curve.json``. ``resume`` continues an unfinished run (one stopped
    by Ctrl-C, or killed). Bad input is a ``ValueError`` with the CLI's
    message; nothing is written then."""
    if config is None:
        text, origin = None, "the embedded default DAgger config"
        over = json.dumps(overrides) if overrides else None
    else:
        text, over, origin = _config(config, overrides)
    _hypodagger.run_dagger(os.fspath(out), text, over, bool(resume), threads, origin)
    return _read_json(os.path.join(os.fspath(out), "curve.json"))


def sweep(
    spec,
    out=None,
    workers: int | None = None,
    shard: int | None = None,
    shards: int | None = None,
    accept_other_builds: bool = False,
) -> dict:
    """Run a sweep spec (a TOML file; its configs are relative to it) into
    ``out`` (default ``runs/out/sweeps/<name>``), skipping finished jobs, as
    ``hypodagger sweep`` does; returns the folder and its ``jobs.json``."""
    args = ["sweep", os.fspath(spec)]
    if out is not None:
        args += ["--out", os.fspath(out)]
    for flag, v in (("--workers", workers), ("--shard", shard), ("--shards", shards)):
        if v is not None:
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError(f"{flag.lstrip('-')}: an integer, not {v!r}")
            args += [flag, str(v)]
    if accept_other_builds:
        args.append("--accept-other-builds")
    dir_ = os.fspath(out) if out is not None else os.fspath(_hypodagger.sweep_dir(os.fspath(spec)))
    _hypodagger.run_command(args)
    return {"dir": dir_, "jobs": _read_json(os.path.join(dir_, "jobs.json"))}


def report(dir, reps: int | None = None, mixed_builds: bool = False) -> dict:
    """The rliable statistics of a finished sweep folder, as ``hypodagger
    report`` writes them (``report.md``, ``report.json``, figures); returns
    ``report.json``."""
    args = ["report", os.fspath(dir)]
    if reps is not None:
        if isinstance(reps, bool) or not isinstance(reps, int):
            raise TypeError(f"reps: an integer, not {reps!r}")
        args += ["--reps", str(reps)]
    if mixed_builds:
        args.append("--mixed-builds")
    _hypodagger.run_command(args)
    return _read_json(os.path.join(os.fspath(dir), "report.json"))


def register_learner(name: str, factory) -> None:
    """Make a learner written in Python available to the Rust DAgger loop as
    ``model = { type = "external", name = NAME }``. ``factory(seed)``
    returns a fresh estimator with ``fit(X, y)`` and ``decision_function(X)``
    or ``predict_proba(X)`` (scikit-learn's convention; ``classes_`` is
    followed when present). Its models are pickled into the run folder and
    its checkpoints. Fitting and scoring hold the GIL: one job at a time
    runs Python."""
    if not callable(factory):
        raise TypeError(f"factory: a callable taking the seed, not {type(factory).__name__}")
    _hypodagger.register_learner(name, factory)
