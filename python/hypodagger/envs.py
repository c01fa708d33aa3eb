"""Gymnasium envs around the Rust ones (PyO3 cannot subclass a Python
class, so each ``gymnasium.Env`` here holds its native core)."""

from __future__ import annotations

import json
import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _hypodagger


def _config(config: Any, overrides: dict) -> tuple[str | None, str | None, str]:
    """(TOML text or None for the embedded default, JSON overrides, origin)."""
    if config is None:
        text, origin = None, "the embedded default config"
    elif isinstance(config, dict):
        text, origin = "", "the config dict"
        overrides = {**config, **overrides}
    elif isinstance(config, (str, os.PathLike)):
        path = os.fspath(config)
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except OSError as e:
            raise ValueError(f"config {path}: cannot read: {e.strerror}") from None
        origin = f"config {path}"
    else:
        raise TypeError(f"config: a path, a dict or None, not {type(config).__name__}")
    return text, (json.dumps(overrides) if overrides else None), origin


class MinesweeperEnv(gymnasium.Env):
    """The paper's modified minesweeper (``hypodagger/Minesweeper-v0``).

    ``config``: a path to a config file, a dict of its tables, or None (the
    embedded default); keyword arguments override tables of it
    (``board={"rows": 8, "cols": 8}``). Observation: the local templates of
    the 8 neighbours, ``(8, channels, size, size)`` float32 (``[features]``:
    inverse distance, then the optional mine-probability and opened
    channels). Action: ``Discrete(8)``, the neighbours N, NE, E, SE, S, SW,
    W, NW; ``action_masks()`` says which are on the board. Reward: 1 on
    success, else 0, less ``action_cost`` per action and ``failure_penalty``
    on failure. ``reset(options={"trial": i})`` plays trial ``i`` of the
    config's test protocol, as the Rust table does.

    ``obs="maps"``: whole-board channels ``(5, rows, cols)`` instead, for
    CNN policies (``map_channels``: inverse distance, coverage, probability,
    opened, agent). ``render_mode="rgb_array"``: the paper's Figure 1 (the
    board, and the inverse distance transform; the hidden structure between
    them only with ``render_truth=True``), ``"ansi"``: the board as text.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: Any = None,
        render_mode: str | None = None,
        action_cost: float = 0.0,
        failure_penalty: float = 0.0,
        obs: str = "templates",
        render_truth: bool = False,
        **overrides: Any,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}: one of {self.metadata['render_modes']} or None")
        text, over, origin = _config(config, overrides)
        if not isinstance(obs, str):
            raise TypeError(f"obs: \"templates\" or \"maps\", not {obs!r}")
        self._core = _hypodagger.MinesweeperCore(text, over, float(action_cost), float(failure_penalty), origin, obs)
        shape = tuple(self._core.obs_shape)
        pad = self._core.padding if obs == "templates" else 0.0
        self.observation_space = spaces.Box(
            low=min(0.0, pad), high=max(1.0, pad), shape=shape, dtype=np.float32
        )
        self.action_space = spaces.Discrete(8)
        self.render_mode = render_mode
        self.render_truth = bool(render_truth)
        #: The channels of ``obs="maps"`` (empty for the templates).
        self.map_channels = list(self._core.map_channels)

    @property
    def n_trials(self) -> int:
        """Trials of the config's test protocol."""
        return self._core.n_trials

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        trial = options.pop("trial", None)
        if options:
            raise ValueError(f"options: unknown keys {sorted(options)} (known: trial)")
        if trial is not None and (not isinstance(trial, (int, np.integer)) or trial < 0):
            raise ValueError(f"options trial = {trial!r}: a trial index, 0 to {self.n_trials - 1}")
        rust_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, info = self._core.reset(rust_seed, None if trial is None else int(trial))
        self._last_obs = obs.reshape(self.observation_space.shape)
        return self._last_obs, info

    def step(self, action):
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            try:
                if np.ndim(action) != 0:
                    raise TypeError
                action = int(action)
            except (TypeError, ValueError):
                raise TypeError(f"action: an integer 0 to 7, not {action!r}") from None
        obs, reward, terminated, truncated, info = self._core.step(int(action))
        self._last_obs = obs.reshape(self.observation_space.shape)
        return self._last_obs, reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """Which of the 8 actions stay on the board."""
        return self._core.action_masks()

    def expert_action(self, name: str = "info-gain") -> int | None:
        """The action expert ``name`` (info-gain, oracle, heuristic, optimal)
        takes here; None when it declines. Only the oracle reads the truth."""
        return self._core.expert_action(name)

    def expert_q(self, name: str = "optimal") -> np.ndarray:
        """The cost-to-go of each of the 8 actions by expert ``name`` (NaN
        where it prices none); ``optimal`` gives the exact Q*."""
        return self._core.expert_q(name)

    def reads_truth(self, name: str = "info-gain") -> bool:
        """Whether expert ``name`` reads the hidden truth (only the oracle)."""
        return self._core.reads_truth(name)

    def render(self):
        if self.render_mode == "ansi":
            return self._core.render_ansi()
        if self.render_mode == "rgb_array":
            return self._core.render_rgb(self.render_truth)
        return None
