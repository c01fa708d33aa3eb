"""What the tests share: a small config and the Rust table's run of it
(HYPODAGGER_BIN names the binary; runs/tests/it/python.rs sets it)."""

import gc
import json
import os
import subprocess
import sys
import threading

import pytest

SMALL_TOML = """name = "py"
[board]
rows = 8
cols = 8
max_actions = 30
[protocol]
poses = 3
starts = 2
[table]
agents = ["HP"]
experts = ["info-gain"]
"""


@pytest.fixture(scope="session")
def small_table(tmp_path_factory):
    """(config path, table.json) of `hypodagger table` on SMALL_TOML."""
    binary = os.environ.get("HYPODAGGER_BIN")
    assert binary, "HYPODAGGER_BIN must name the hypodagger binary (runs/tests/it/python.rs sets it)"
    d = tmp_path_factory.mktemp("table")
    cfg = d / "c.toml"
    cfg.write_text(SMALL_TOML)
    out = d / "out"
    subprocess.run([binary, "table", "--quiet", "--config", str(cfg), "--out", str(out)], check=True)
    return cfg, json.loads((out / "table.json").read_text())


@pytest.fixture
def on_another_thread():
    """`run(env, act)`: hand `env` (its only reference) to a new thread,
    which calls `act(env)` and drops it there, as a threaded vector env or
    a GC on another thread does. Returns the exceptions raised there (a
    pyo3 panic is a BaseException) and the unraisable ones (a class that
    cannot be dropped on that thread reports one and leaks)."""

    def run(box, act):
        errors, unraisable = [], []

        def elsewhere():
            try:
                env = box.pop()
                act(env)
                del env
                gc.collect()
            except BaseException as x:
                errors.append(repr(x))

        hook, sys.unraisablehook = sys.unraisablehook, unraisable.append
        try:
            t = threading.Thread(target=elsewhere)
            t.start()
            t.join()
        finally:
            sys.unraisablehook = hook
        return errors + [repr(u.exc_value) for u in unraisable]

    return run
