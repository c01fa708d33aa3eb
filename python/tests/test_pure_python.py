"""The benchmark's pure-Python env (python/bench/pure_minesweeper.py) is the
same env as the Rust one: on every trial of the small protocol, the same
observations, rewards, endings and hypothesis counts step by step."""

import pathlib
import sys

import gymnasium as gym
import numpy as np

import hypodagger  # noqa: F401  (registers the env)

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))
from pure_minesweeper import PureMinesweeper  # noqa: E402


def test_the_pure_python_env_gives_the_rust_envs_observations(small_table):
    cfg, table = small_table
    where = {(t["pose_index"], t["start_index"]): (t["pose"], t["start"]) for t in table["trials"]}
    env = gym.make("hypodagger/Minesweeper-v0", config=str(cfg)).unwrapped
    pure = PureMinesweeper(8, 8, max_actions=30)
    steps = 0
    for t in range(env.n_trials):
        obs, info = env.reset(seed=0, options={"trial": t})
        pose, start = where[(info["pose_index"], info["start_index"])]
        pobs = pure.reset_to(pure.footprint_of(pose["row"], pose["col"], pose["rotation"]), start["row"] * 8 + start["col"])
        assert np.allclose(obs, pobs, atol=1e-6)
        assert info["hypotheses"] == len(pure.alive)
        rng = np.random.default_rng(t)
        while True:
            a = int(rng.choice(np.flatnonzero(env.action_masks())))
            assert np.array_equal(env.action_masks(), pure.legal())
            obs, r, term, trunc, info = env.step(a)
            pobs, pr, pterm, ptrunc, pinfo = pure.step(a)
            steps += 1
            assert np.allclose(obs, pobs, atol=1e-6), (t, steps)
            assert (r, term, trunc, info["hypotheses"]) == (pr, pterm, ptrunc, pinfo["hypotheses"])
            if term or trunc:
                break
    assert steps > env.n_trials
