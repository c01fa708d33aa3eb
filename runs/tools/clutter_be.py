#!/usr/bin/env python3
"""BE from Python: the clutter table's BE recipe written against
`hypodagger/Clutter-v0`'s candidate features (`obs="candidates"`) with
scikit-learn, beside the Rust table's BE on the same test trials.

    target/pyenv-be/bin/python runs/tools/clutter_be.py --seeds 10 --jobs 2 --out runs/out/clutter-be

(target/pyenv-be: python/requirements-be.txt and the wheel; docs/python.md).
For each base seed s (1..N, the clutter table sweep's seeds): the
expert's demonstrations (`[demos] expert` and `episodes` of the config) on
training scenes (the env's seeded resets), every detection offered
(`objects=64`); in each demonstrated state the expert's action is a
positive and every other feasible action a negative; an RBF SVC with the
config's `[svm]` C, gamma and class weights is fitted on the rows; on each
of the test protocol's trials the agent plays the feasible action of
highest decision value. The Rust side is `hypodagger.table` with `seed =
s` and BE alone, in this process. Trials are paired by (placement,
layout). Writes OUT/results.json and OUT/results.md (temporary file +
rename each).

Where the recipes differ: the Rust BE's negatives are the candidates near
the last action (`[features] local_radius`, all of them before the first
action), here every feasible action; it scores both arms' twins of an
action, here the first arm that can (the arm changes only what is
reachable); its demonstrations are its own seed stream's scenes.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import tempfile
import time

import numpy as np

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]

import gymnasium as gym

import hypodagger
from compare_common import die, write_atomic


def make_env(config: str | None, seed: int):
    over = {"seed": seed}
    return gym.make("hypodagger/Clutter-v0", config=config, objects=64, obs="candidates", **over).unwrapped


def demonstrations(env, expert: str, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Rows and labels of `episodes` demonstrated training episodes, and the states."""
    xs, ys, states = [], [], 0
    for k in range(episodes):
        obs, info = env.reset(seed=seed * 1_000_003 + k)
        while info["outcome"] is None:
            a = env.expert_action(expert)
            if a is None:
                break
            m = env.action_masks()
            idx = np.flatnonzero(m)
            xs.append(obs[idx])
            ys.append((idx == a).astype(np.int64))
            states += 1
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
    return np.concatenate(xs), np.concatenate(ys), states


def evaluate(env, model) -> list[dict]:
    """Each test trial played by the feasible action of highest decision value."""
    out = []
    for t in range(env.n_trials):
        obs, info = env.reset(options={"trial": t})
        key = {"pose_index": info["placement_index"], "start_index": info["layout_index"]}
        while info["outcome"] is None:
            idx = np.flatnonzero(env.action_masks())
            if len(idx) == 0:
                break
            a = int(idx[int(np.argmax(model.decision_function(obs[idx])))])
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        out.append({**key, "success": info["outcome"] == "success", "actions": info["actions"]})
    return out


def one_seed(config: str | None, cfg: dict, seed: int, expert: str, episodes: int) -> dict:
    from sklearn.svm import SVC

    svm = cfg.get("svm", {})
    env = make_env(config, seed)
    t0 = time.perf_counter()
    x, y, states = demonstrations(env, expert, episodes, seed)
    t1 = time.perf_counter()
    weight = svm.get("class_weight", "balanced")
    model = SVC(
        kernel="rbf",
        C=svm.get("c", 1.0),
        gamma=svm.get("gamma", 0.5),
        class_weight="balanced" if weight == "balanced" else None,
    ).fit(x, y)
    t2 = time.perf_counter()
    trials = evaluate(env, model)
    t3 = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        over = {"seed": seed, "table": {"agents": ["BE"], "experts": []}}
        t4 = time.perf_counter()
        rust = hypodagger.table(config=config, out=os.path.join(scratch, "t"), env="clutter", **over)
        t5 = time.perf_counter()
    return {
        "seed": seed,
        "states": states,
        "samples": int(len(y)),
        "support_vectors": int(model.n_support_.sum()),
        "seconds": {"demos": t1 - t0, "fit": t2 - t1, "eval": t3 - t2, "rust_table": t5 - t4},
        "python": trials,
        "rust": [
            {k: t[k] for k in ("pose_index", "start_index", "success", "actions")}
            for t in rust["trials"]
            if t["agent"] == "BE"
        ],
        "rust_samples": rust["demonstrations"]["samples"]["BE"],
    }


def one_seed_job(args: tuple) -> dict:
    return one_seed(*args)


def summarise(runs: list[dict]) -> tuple[dict, str]:
    def rate(trials):
        return float(np.mean([t["success"] for t in trials]))

    py = [rate(r["python"]) for r in runs]
    rs = [rate(r["rust"]) for r in runs]
    diff = [a - b for a, b in zip(py, rs)]
    won = lost = 0
    for r in runs:
        rust = {(t["pose_index"], t["start_index"]): t["success"] for t in r["rust"]}
        for t in r["python"]:
            other = rust[(t["pose_index"], t["start_index"])]
            won += int(t["success"] and not other)
            lost += int(other and not t["success"])
    ci = lambda v: hypodagger.bootstrap([v], reps=50_000, seed=7)  # noqa: E731
    s = {
        "seeds": [r["seed"] for r in runs],
        "python": ci(py),
        "rust": ci(rs),
        "paired": ci(diff),
        "won_lost": [won, lost],
        "mcnemar_p": mcnemar(won, lost),
        "seconds": {k: float(np.mean([r["seconds"][k] for r in runs])) for k in runs[0]["seconds"]},
    }
    f = lambda t: f"{t[0]:.3f} ({t[1]:.3f} to {t[2]:.3f})"  # noqa: E731
    sec = s["seconds"]
    md = "\n".join(
        [
            f"BE on the clutter table's test trials, {len(runs)} base seeds ({runs[0]['seed']}..{runs[-1]['seed']}); "
            "mean over seeds, 95% bootstrap intervals; paired: Python minus Rust on the same seed",
            "",
            "| BE | success | seconds a seed (demonstrations, fit, test) |",
            "|---|---|---|",
            f"| Python: scikit-learn SVC on `obs=\"candidates\"` | {f(s['python'])} | "
            f"{sec['demos']:.0f}, {sec['fit']:.1f}, {sec['eval']:.0f} |",
            f"| Rust: `hypodagger table --env clutter`, BE alone | {f(s['rust'])} | {sec['rust_table']:.0f} (the whole table) |",
            "",
            f"Paired: {f(s['paired'])}; trials won / lost by Python {won} / {lost}, exact McNemar p = {s['mcnemar_p']:.3f}.",
            "",
        ]
    )
    return s, md


def mcnemar(won: int, lost: int) -> float:
    from math import comb

    n = won + lost
    if n == 0:
        return 1.0
    k = min(won, lost)
    p = sum(comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * p)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", help="a clutter table config (default: the embedded runs/configs/clutter.toml)")
    ap.add_argument("--seeds", type=int, default=10, help="base seeds 1..N (default: %(default)s)")
    ap.add_argument("--first", type=int, default=1, help="the first base seed (default: %(default)s)")
    ap.add_argument("--episodes", type=int, help="demonstrated episodes (default: the config's demos.episodes)")
    ap.add_argument("--jobs", type=int, default=1, help="seeds run at once, one process each (default: %(default)s)")
    ap.add_argument("--out", default="runs/out/clutter-be", help="output folder (default: %(default)s)")
    a = ap.parse_args()
    for flag, v in (("--seeds", a.seeds), ("--first", a.first), ("--jobs", a.jobs)):
        if v < 1:
            die(f"{flag} {v}: at least 1")
    if a.episodes is not None and a.episodes < 1:
        die(f"--episodes {a.episodes}: at least 1")
    if a.config is None:
        cfg = tomllib.loads(hypodagger.default_config("clutter"))
    else:
        try:
            with open(a.config, "rb") as fh:
                cfg = tomllib.load(fh)
        except OSError as e:
            die(f"--config {a.config}: cannot read: {e.strerror}")
        except tomllib.TOMLDecodeError as e:
            die(f"--config {a.config}: {e}")
    demos = cfg.get("demos", {})
    expert = demos.get("expert", "oracle")
    episodes = a.episodes or demos.get("episodes", 40)
    try:
        import sklearn  # noqa: F401
    except ImportError:
        die("scikit-learn is not installed in this Python (pip install scikit-learn)")
    try:
        make_env(a.config, a.first)  # the config's errors, before any seed runs
    except ValueError as e:
        die(str(e))
    os.makedirs(a.out, exist_ok=True)
    # Each seed is independent of the others, so --jobs changes no result.
    jobs = [(a.config, cfg, s, expert, episodes) for s in range(a.first, a.first + a.seeds)]
    with multiprocessing.get_context("spawn").Pool(min(a.jobs, len(jobs))) as pool:
        runs = []
        for r in pool.imap(one_seed_job, jobs):
            py = np.mean([t["success"] for t in r["python"]])
            ru = np.mean([t["success"] for t in r["rust"]])
            print(f"seed {r['seed']}: Python {py:.2f}, Rust {ru:.2f} ({r['samples']} samples, {r['states']} states)", flush=True)
            runs.append(r)
    summary, md = summarise(runs)
    write_atomic(os.path.join(a.out, "results.json"), json.dumps({"summary": summary, "runs": runs}, indent=1).encode())
    write_atomic(os.path.join(a.out, "results.md"), md.encode())
    print(md)


if __name__ == "__main__":
    main()
