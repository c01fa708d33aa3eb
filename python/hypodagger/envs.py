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


def _config(
    config: Any, overrides: dict, default_origin: str = "the embedded default config"
) -> tuple[str | None, str | None, str]:
    """(TOML text or None for the embedded default, JSON overrides, origin)."""
    if config is None:
        text, origin = None, default_origin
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


class _RustEnv(gymnasium.Env):
    """What both envs share: the native core ``self._core``, seeded resets
    and protocol trials, the step's checks, masks, experts, rendering."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}
    #: Whether ``reset(options={"episode": seed})`` plays the CLI's episode.
    _episodes = False

    def _setup(self, render_mode, render_truth) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}: one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.render_truth = bool(render_truth)

    @property
    def n_trials(self) -> int:
        """Trials of the config's test protocol."""
        return self._core.n_trials

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        trial = options.pop("trial", None)
        episode = options.pop("episode", None) if self._episodes else None
        if options:
            known = "trial, episode" if self._episodes else "trial"
            raise ValueError(f"options: unknown keys {sorted(options)} (known: {known})")
        if trial is not None and episode is not None:
            raise ValueError("options: trial and episode name two different episodes; give one")
        for key, v, what in (("trial", trial, f"a trial index, 0 to {self.n_trials - 1}"), ("episode", episode, "a seed")):
            if v is not None and (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0):
                raise ValueError(f"options {key} = {v!r}: {what}")
        if episode is not None:
            obs, info = self._core.reset(int(episode), None, True)
        else:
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
                raise TypeError(f"action: an integer 0 to {self.action_space.n - 1}, not {action!r}") from None
        obs, reward, terminated, truncated, info = self._core.step(int(action))
        self._last_obs = obs.reshape(self.observation_space.shape)
        return self._last_obs, reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """Which actions do something here (sb3-contrib's MaskablePPO convention)."""
        return self._core.action_masks()

    def expert_action(self, name: str = "info-gain") -> int | None:
        """The action expert ``name`` takes in the current state; None when it
        declines (or acts outside this env's action set). Only the oracle
        reads the truth (``reads_truth``)."""
        return self._core.expert_action(name)

    def reads_truth(self, name: str = "info-gain") -> bool:
        """Whether expert ``name`` reads the hidden truth (only the oracle)."""
        return self._core.reads_truth(name)

    def render(self):
        if self.render_mode == "ansi":
            return self._core.render_ansi()
        if self.render_mode == "rgb_array":
            return self._core.render_rgb(self.render_truth)
        return None


class MinesweeperEnv(_RustEnv):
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
    ``reset(options={"episode": s})`` plays the episode ``hypodagger
    episode --seed s`` plays (``info["cell"]`` is where the agent is).
    """

    _episodes = True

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
        self._setup(render_mode, render_truth)
        if not isinstance(obs, str):
            raise TypeError(f"obs: \"templates\" or \"maps\", not {obs!r}")
        text, over, origin = _config(config, overrides)
        self._core = _hypodagger.MinesweeperCore(text, over, float(action_cost), float(failure_penalty), origin, obs)
        shape = tuple(self._core.obs_shape)
        pad = self._core.padding if obs == "templates" else 0.0
        self.observation_space = spaces.Box(low=min(0.0, pad), high=max(1.0, pad), shape=shape, dtype=np.float32)
        self.action_space = spaces.Discrete(8)
        #: The channels of ``obs="maps"`` (empty for the templates).
        self.map_channels = list(self._core.map_channels)

    def expert_q(self, name: str = "optimal") -> np.ndarray:
        """The cost-to-go of each of the 8 actions by expert ``name`` (NaN
        where it prices none); ``optimal`` gives the exact Q*."""
        return self._core.expert_q(name)


class ClutterEnv(_RustEnv):
    """Object search in tabletop clutter (``hypodagger/Clutter-v0``): the
    dual-arm robot, rapier physics, the noisy depth camera, segmentation,
    the view-based classifier and the hypotheses on the table plane of the
    Rust ``clutter`` env.

    ``config``: a clutter table config (a path, a dict of its tables, or
    None: the embedded ``runs/configs/clutter.toml``); keyword arguments
    override tables. The robot acts locally, as the paper's agents: the
    ``objects`` detections nearest where it last acted are offered, each as
    the ``(5, size, size)`` templates of the table-plane maps (hypothesis
    mass, inverse distance, occupancy, height, nearness to the bin's edge;
    ``[features]``), so the observation is ``(objects, 5, size, size)`` float32 (zeros where fewer
    are seen). Action: ``Discrete(objects x 5)``, slot ``a // 5`` and
    primitive ``primitives[a % 5]`` (pick, four pushes), by the first arm
    that can; ``action_masks()`` names the feasible ones, an infeasible
    action spends one of the budget.

    ``obs="candidates"``: each action observed instead as the features the
    Rust table's BE scores it by, ``(objects x 5, d)`` float32: row ``a``
    is action ``a``'s template (turned to a push's own frame with
    ``[features] aligned``) and its primitive, arm, memory, centre and
    look-ahead features as the config turns them on, zeros where it is
    infeasible; ``candidate_names`` names the ``d`` columns. A scorer over
    these rows, trained on an expert's choices, is BE's recipe
    (``runs/tools/clutter_be.py``).

    Reward, ``terminated`` /
    ``truncated`` and ``reset(options={"trial": i})`` (the test protocol's
    placement and layout) as in ``Minesweeper-v0``. ``render_mode=
    "rgb_array"``: the paper's Figure 3 (the simulator's scene from above
    only with ``render_truth=True``); ``"ansi"``: the slots as text.

    Building the env loads (or, the first time, builds and caches) the
    classifier and its calibration (``HYPODAGGER_CACHE``).
    """

    def __init__(
        self,
        config: Any = None,
        render_mode: str | None = None,
        action_cost: float = 0.0,
        failure_penalty: float = 0.0,
        objects: int = 8,
        render_truth: bool = False,
        obs: str = "templates",
        **overrides: Any,
    ):
        self._setup(render_mode, render_truth)
        if isinstance(objects, bool) or not isinstance(objects, (int, np.integer)):
            raise TypeError(f"objects: an integer, not {objects!r}")
        if not isinstance(obs, str):
            raise TypeError(f"obs: \"templates\" or \"candidates\", not {obs!r}")
        text, over, origin = _config(config, overrides, default_origin="the embedded clutter config")
        # Files a config names (objects_file) are relative to its folder.
        base = None
        if isinstance(config, (str, os.PathLike)):
            base = os.path.dirname(os.fspath(config)) or "."
        self._core = _hypodagger.ClutterCore(
            text, over, float(action_cost), float(failure_penalty), origin, int(objects), base, obs
        )
        shape = tuple(self._core.obs_shape)
        self.observation_space = spaces.Box(low=0.0, high=1.0, shape=shape, dtype=np.float32)
        self.action_space = spaces.Discrete(self._core.n_actions)
        #: The primitives in an action's order within a slot.
        self.primitives = list(self._core.primitives)
        #: The columns of ``obs="candidates"`` by name (template cells as
        #: ``channel[row,col]``: offsets in z and x, or for an aligned push
        #: to the side and ahead; then the primitive's, the arm's, ...).
        self.candidate_names = list(self._core.candidate_names)

    def expert_q(self, name: str = "oracle") -> np.ndarray:
        """Expert ``name``'s price of each action, lower is better (its
        ``cost_to_go``: that of the action, else of its other arm's twin),
        NaN where it prices none; an expert that prices nothing is a
        ``ValueError``. Only the oracle prices, and it reads the truth
        (``reads_truth``): one step ahead, the target pixels seen now less
        its score of the action (the pixels it would then see, and a bonus
        where the target would then be named, graspable or carried out), for
        the actions it tries (on what stands in front of or next to the
        target, and that do not lose it). Its own action is the cheapest."""
        return self._core.expert_q(name)
