"""The Rust engines from Python: the DAgger loop writes the same run folder
as ``hypodagger dagger`` (curves, checkpoints, models, plots)."""

from __future__ import annotations

import json
import os
from typing import Any

from . import _hypodagger
from .envs import _config


def dagger(out, config: Any = None, resume: bool = False, threads: int | None = None, **overrides: Any) -> dict:
    """Run the DAgger config (a path, a dict of its tables, or None for the
    embedded default; keyword arguments override tables) into the run folder
    ``out``, as ``hypodagger dagger --config … --out …`` does, and return
    its ``curve.json``. ``resume`` continues an unfinished run. Bad input is
    a ``ValueError`` with the CLI's message; nothing is written then."""
    if config is None:
        text, origin = None, "the embedded default DAgger config"
        over = json.dumps(overrides) if overrides else None
    else:
        text, over, origin = _config(config, overrides)
    _hypodagger.run_dagger(os.fspath(out), text, over, bool(resume), threads, origin)
    with open(os.path.join(os.fspath(out), "curve.json"), encoding="utf-8") as f:
        return json.load(f)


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
