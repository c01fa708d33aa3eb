"""What the tests share: a small config and the Rust table's run of it
(HYPODAGGER_BIN names the binary; runs/tests/it/python.rs sets it)."""

import json
import os
import subprocess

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
