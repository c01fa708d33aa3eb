"""hypodagger from Python: the paper's minesweeper and the clutter table
search as Gymnasium envs, their experts asked in the env's state, the Rust
engines (table, DAgger, sweep, report) as functions.

    import gymnasium as gym
    import hypodagger  # registers the envs
    env = gym.make("hypodagger/Minesweeper-v0")      # or "hypodagger/Clutter-v0"

The env runs in Rust (``hypodagger._hypodagger``); the config is the same
TOML the command line reads.
"""

import gymnasium

from . import _hypodagger
from .engine import dagger, register_learner, report, sweep, table
from .envs import ClutterEnv, MinesweeperEnv

__all__ = [
    "ClutterEnv",
    "MinesweeperEnv",
    "BUILD",
    "bootstrap",
    "dagger",
    "default_config",
    "register_learner",
    "report",
    "sweep",
    "table",
]

#: The Rust build inside (crate version + a hash of its sources), as
#: ``hypodagger --version`` prints it.
BUILD = _hypodagger.BUILD


def bootstrap(scores, stat: str = "mean", reps: int = 50_000, confidence: float = 0.95, seed: int = 0):
    """``stat`` ("mean" or "iqm") of ``scores`` — a list of tasks, each a list
    of runs' scores — with its ``confidence`` percentile interval from
    ``reps`` stratified bootstrap resamples (runs resampled within each
    task), seeded: the statistics ``hypodagger report`` prints. Returns
    ``(point, low, high)``."""
    return _hypodagger.bootstrap([[float(x) for x in t] for t in scores], stat, reps, confidence, seed)


def default_config(env: str = "minesweeper", kind: str = "table") -> str:
    """The embedded default config (TOML) of ``env``: the table's (as
    ``cargo run`` plays it) or, with ``kind="dagger"``, the DAgger loop's."""
    return _hypodagger.default_config(env, kind)


for _id, _entry in (("Minesweeper-v0", "MinesweeperEnv"), ("Clutter-v0", "ClutterEnv")):
    if f"hypodagger/{_id}" not in gymnasium.registry:
        gymnasium.register(id=f"hypodagger/{_id}", entry_point=f"hypodagger.envs:{_entry}")
