"""hypodagger from Python: the paper's minesweeper as a Gymnasium env, its
experts asked in the env's state.

    import gymnasium as gym
    import hypodagger  # registers the envs
    env = gym.make("hypodagger/Minesweeper-v0")

The env runs in Rust (``hypodagger._hypodagger``); the config is the same
TOML the command line reads.
"""

import gymnasium

from . import _hypodagger
from .engine import dagger, register_learner
from .envs import MinesweeperEnv

__all__ = ["MinesweeperEnv", "BUILD", "dagger", "default_config", "register_learner"]

#: The Rust build inside (crate version + a hash of its sources), as
#: ``hypodagger --version`` prints it.
BUILD = _hypodagger.BUILD


def default_config() -> str:
    """The embedded default config (TOML), as ``cargo run`` uses it."""
    return _hypodagger.default_config()


if "hypodagger/Minesweeper-v0" not in gymnasium.registry:
    gymnasium.register(id="hypodagger/Minesweeper-v0", entry_point="hypodagger.envs:MinesweeperEnv")
