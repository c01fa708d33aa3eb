"""What runs/tools/imitation_compare.py, maskable_ppo.py and clutter_be.py share: the
one-line error and exit 2, writes via a temporary file and a rename, the
DAgger config's env as `hypodagger/Minesweeper-v0`."""

from __future__ import annotations

import os
import sys
import tempfile

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]

import gymnasium as gym

import hypodagger  # noqa: F401  (registers the envs)


def die(msg: str) -> None:
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def write_atomic(path: str, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path) or ".", prefix=".tmp-")
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def save_figure(fig, path: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path) or ".", prefix=".tmp-", suffix=".png")
    os.close(fd)
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)


def load_config(path: str) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        die(f"--config {path}: cannot read: {e.strerror}")
    except tomllib.TOMLDecodeError as e:
        die(f"--config {path}: {e}")
    raise AssertionError("unreachable")


def make_env(cfg: dict):
    """The env and test protocol of a DAgger config (its board, features,
    base seed and protocol), as the Rust loop plays them."""
    c = {"seed": cfg["seed"], "board": cfg["board"], "features": cfg["features"], "protocol": cfg["protocol"]}
    return gym.make("hypodagger/Minesweeper-v0", config=c)
