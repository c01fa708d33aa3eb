#!/usr/bin/env python3
"""An RL reference for the DAgger comparison: sb3-contrib's MaskablePPO on
`hypodagger/Minesweeper-v0` with the env's `action_masks()`, test success
against environment steps, beside DAgger's success against expert labels
(from runs/tools/imitation_compare.py's results.json).

    target/pyenv-imitation/bin/python runs/tools/maskable_ppo.py --seeds 5 --steps 200000 \\
        --compare runs/out/imitation-compare/results.json

The env is the DAgger config's (board, features, base seed, test protocol)
with the paper's terminal reward (1 on success, else 0; no shaping).
MaskablePPO runs with SB3's defaults ("MlpPolicy", n_steps 2048, batch 64,
10 epochs, lr 3e-4), one env, seeded. Every --eval-every steps the policy is
evaluated on the config's test protocol (deterministic, masked), exactly
the trials the Rust loop plays. Writes OUT/ppo.json, OUT/ppo.md and
OUT/ppo.png (temporary file + rename each).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

import hypodagger
from compare_common import die, load_config, make_env, save_figure, write_atomic


def evaluate(model, envs: list) -> float:
    n = envs[0].unwrapped.n_trials
    resets = [envs[i].reset(options={"trial": i}) for i in range(n)]
    obs = np.stack([o for o, _ in resets])
    active = np.array([info["outcome"] is None for _, info in resets])
    success = np.array([info["outcome"] == "success" for _, info in resets])
    while active.any():
        idx = np.flatnonzero(active)
        masks = np.stack([envs[i].unwrapped.action_masks() for i in idx])
        acts, _ = model.predict(obs[idx], action_masks=masks, deterministic=True)
        for k, i in enumerate(idx):
            o, _, term, trunc, info = envs[i].step(int(acts[k]))
            obs[i] = o
            if term or trunc:
                active[i] = False
                success[i] = info["outcome"] == "success"
    return float(success.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="runs/configs/dagger.toml", help="the DAgger config (default: %(default)s)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N (default: %(default)s)")
    ap.add_argument("--steps", type=int, default=200_000, help="env steps per seed (default: %(default)s)")
    ap.add_argument("--eval-every", type=int, default=10_000, help="steps between evaluations (default: %(default)s)")
    ap.add_argument("--compare", help="imitation_compare.py's results.json, drawn beside")
    ap.add_argument("--out", default="runs/out/maskable-ppo", help="output folder (default: %(default)s)")
    a = ap.parse_args()
    for flag, v in (("--seeds", a.seeds), ("--steps", a.steps), ("--eval-every", a.eval_every)):
        if v < 1:
            die(f"{flag} {v}: at least 1")
    cfg = load_config(a.config)
    compare = None
    if a.compare:
        try:
            with open(a.compare, encoding="utf-8") as f:
                compare = json.load(f)
        except (OSError, ValueError) as e:
            die(f"--compare {a.compare}: {e}")
    os.makedirs(a.out, exist_ok=True)

    import torch as th
    from sb3_contrib import MaskablePPO

    n = make_env(cfg).unwrapped.n_trials
    eval_envs = [make_env(cfg) for _ in range(n)]
    runs = []
    for s in range(1, a.seeds + 1):
        th.manual_seed(s)
        env = make_env(cfg)
        env.reset(seed=s)
        model = MaskablePPO("MlpPolicy", env, seed=s, verbose=0)
        curve = [{"steps": 0, "success": evaluate(model, eval_envs)}]
        t0 = time.perf_counter()
        while model.num_timesteps < a.steps:
            model.learn(total_timesteps=a.eval_every, reset_num_timesteps=False)
            curve.append({"steps": int(model.num_timesteps), "success": evaluate(model, eval_envs)})
        secs = time.perf_counter() - t0
        runs.append({"seed": s, "curve": curve, "seconds": secs})
        print(f"MaskablePPO seed {s}: success {curve[-1]['success']:.2f} after {curve[-1]['steps']} steps, {secs:.0f}s", flush=True)

    steps = [p["steps"] for p in runs[0]["curve"]]
    grid = [[r["curve"][k]["success"] for r in runs] for k in range(len(steps))]
    final = hypodagger.bootstrap([grid[-1]], reps=50_000, seed=7)
    lines = [
        f"MaskablePPO (sb3-contrib defaults, masked), {a.seeds} seeds, terminal reward only:",
        f"test success after {steps[-1]} env steps {final[0]:.3f} ({final[1]:.3f}–{final[2]:.3f}, 95% stratified bootstrap)",
    ]
    dagger_refs = []
    if compare:
        rows = compare["rows"]
        rounds = max(r["round"] for r in rows) + 1
        for key in sorted({(r["side"], r["learner"]) for r in rows if r["method"] == "dagger"}):
            last = [r for r in rows if (r["side"], r["learner"]) == key and r["method"] == "dagger" and r["round"] == rounds - 1]
            succ = float(np.mean([r["plain"] for r in last]))
            labels = float(np.mean([r["labels"] for r in last]))
            mean_curve = [float(np.mean(g)) for g in grid]
            reach = next((st for st, m in zip(steps, mean_curve) if m >= succ), None)
            dagger_refs.append((key, succ, labels))
            where = f"PPO's mean reaches it after {reach} env steps" if reach is not None else f"PPO's mean does not reach it in {steps[-1]} env steps"
            lines.append(f"{key[0]} {key[1]} DAgger: {succ:.3f} with {labels:.0f} labels; {where}")
    text = "\n".join(lines) + "\n"
    write_atomic(os.path.join(a.out, "ppo.json"), json.dumps({"config": a.config, "runs": runs}, indent=1).encode())
    write_atomic(os.path.join(a.out, "ppo.md"), text.encode())

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    m = np.array([np.mean(g) for g in grid])
    lo = np.array([hypodagger.bootstrap([g], reps=2000, seed=7)[1] for g in grid])
    hi = np.array([hypodagger.bootstrap([g], reps=2000, seed=7)[2] for g in grid])
    ax1.plot(steps, m, color="C3", label="MaskablePPO (mean, 95% CI)")
    ax1.fill_between(steps, lo, hi, color="C3", alpha=0.2)
    for k, (key, succ, labels) in enumerate(dagger_refs):
        ax1.axhline(succ, ls="--", color=f"C{k}", lw=1, label=f"{key[0]} {key[1]} DAgger, {labels:.0f} labels")
    ax1.set_xlabel("environment steps (RL)")
    ax1.set_ylabel("test success")
    ax1.set_ylim(0, 1.02)
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    if compare:
        rows = compare["rows"]
        for k, key in enumerate(sorted({(r["side"], r["learner"]) for r in rows if r["method"] == "dagger"})):
            rs = [r for r in rows if (r["side"], r["learner"]) == key and r["method"] == "dagger"]
            rounds = sorted({r["round"] for r in rs})
            xs = [np.mean([r["labels"] for r in rs if r["round"] == q]) for q in rounds]
            ys = [np.mean([r["plain"] for r in rs if r["round"] == q]) for q in rounds]
            ax2.plot(xs, ys, marker="o", ms=3, color=f"C{k}", label=f"{key[0]} {key[1]} DAgger")
        ax2.set_xlabel("expert labels (DAgger)")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, os.path.join(a.out, "ppo.png"))
    print(text)


if __name__ == "__main__":
    main()
