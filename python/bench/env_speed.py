"""Steps per second of hypodagger/Minesweeper-v0 from Python against the
pure-Python/numpy env of pure_minesweeper.py (the same env, checked step by
step in python/tests/test_pure_python.py), on the same board, with random
legal actions, in one process, one after the other:

    target/pyenv/bin/python python/bench/env_speed.py [--steps N] [--rows R]

Prints a Markdown table and writes it (with the raw numbers) as JSON to
--out (default target/bench/env_speed.json).
"""

import argparse
import json
import os
import sys
import time

import gymnasium as gym
import numpy as np

import hypodagger

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pure_minesweeper import PureMinesweeper  # noqa: E402


def rate(reset, step, legal, steps, seed):
    """Steps per second; the random legal action costs about 2 us (a
    pre-drawn uniform indexes the legal list), so the env is what is timed."""
    rng = np.random.default_rng(seed)
    us = rng.random(steps).tolist()
    reset(rng)
    done, episodes = 0, 1
    t = time.perf_counter()
    while done < steps:
        idx = [i for i, ok in enumerate(legal().tolist()) if ok]
        a = idx[int(us[done] * len(idx))]
        _, _, term, trunc, _ = step(a)
        done += 1
        if term or trunc:
            reset(rng)
            episodes += 1
    return done / (time.perf_counter() - t), episodes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rows", type=int, default=10)
    ap.add_argument("--out", default="target/bench/env_speed.json")
    a = ap.parse_args()
    if a.steps < 1 or a.rows < 3:
        ap.error(f"--steps {a.steps} --rows {a.rows}: need at least 1 step and 3 rows")
    board = {"rows": a.rows, "cols": a.rows, "max_actions": 100}
    made = gym.make("hypodagger/Minesweeper-v0", board=board)
    core = made.unwrapped
    pure = PureMinesweeper(a.rows, a.rows, max_actions=100)
    # Seeded once, as a training loop does; later resets draw from np_random.
    made.reset(seed=1)
    rows = []
    for name, reset, step, legal in [
        ("hypodagger (gym.make, wrappers)", lambda r: made.reset(), made.step, core.action_masks),
        ("hypodagger (unwrapped)", lambda r: core.reset(), core.step, core.action_masks),
        ("pure Python + numpy", pure.reset, pure.step, pure.legal),
    ]:
        per_s, episodes = rate(reset, step, legal, a.steps, 1)
        rows.append({"env": name, "steps_per_s": per_s, "episodes": episodes})
    base = rows[-1]["steps_per_s"]
    print(f"| env, {a.rows} x {a.rows}, {a.steps} random legal steps | steps/s | x pure Python |")
    print("|---|---|---|")
    for r in rows:
        print(f"| {r['env']} | {r['steps_per_s']:,.0f} | {r['steps_per_s'] / base:.1f} |")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump({"rows": a.rows, "steps": a.steps, "build": hypodagger.BUILD, "results": rows}, f, indent=2)
    os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
