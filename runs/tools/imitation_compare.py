#!/usr/bin/env python3
"""hypodagger's DAgger against HumanCompatibleAI `imitation` 1.0.1's, on the
same env, expert, schedule and test protocol.

    bash python/venv.sh pyenv-imitation python/requirements-imitation.txt
    target/pyenv-imitation/bin/pip install target/wheels/hypodagger-*.whl
    target/pyenv-imitation/bin/python runs/tools/imitation_compare.py --seeds 10

Both sides read the DAgger config (default runs/configs/dagger.toml): its
board, features, base seed, rounds, episodes per round, exponential beta
schedule and test protocol.

* hypodagger: `hypodagger.dagger` with MC-SVM and MC-MLP (the config's
  learners of those names), each with its BC baseline on the same labels,
  one thread, on seeds 1..N.
* imitation: `SimpleDAggerTrainer` with its default BC policy (SB3's MLP
  policy, 32 x 32, torch on the CPU, BC's defaults: batch 32, Adam, 4 epochs
  per round), `ExponentialBetaSchedule(p)`, `expert_policy =
  hypodagger.policies.ExpertPolicy(venv, expert)`; each round is one call of
  its own `train` (>= episodes_per_round episodes, and imitation's floor of
  one batch of steps). BC alone: the same BC trainer on the first L expert
  transitions, L = the DAgger run's labels after each round (as hypodagger's
  BC baseline gets its DAgger run's label counts). BC's logging roll-outs
  and progress bars are turned off (they are not the algorithm).
* Evaluation: every round, the config's test protocol (`reset(options=
  {"trial": i})` plays exactly the trials the Rust loop plays), the policy's
  deterministic action; `masked` also reports the same policy with the
  off-board actions masked out (hypodagger's decoders only choose cells on
  the board; imitation's policy can waste actions off it).

Writes OUT/results.json (every round of every run), OUT/summary.md (final
round success: mean over seeds with a 95% stratified-bootstrap interval,
labels, seconds per round) and OUT/curves.png, each via a temporary file
and a rename; OUT/hypodagger/ holds the Rust runs' folders.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

import hypodagger
from compare_common import die, load_config, make_env, save_figure, write_atomic


def evaluate(policy, cfg: dict, envs: list) -> dict:
    """Success on every test trial, all trials stepped as one batch."""
    import torch as th

    n = envs[0].unwrapped.n_trials
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    out = {}
    for masked in (False, True):
        resets = [envs[i].reset(options={"trial": i}) for i in range(n)]
        obs = np.stack([o for o, _ in resets])
        # A trial can end at its start (the first cell leaves one pose).
        active[:] = [info["outcome"] is None for _, info in resets]
        success[:] = [info["outcome"] == "success" for _, info in resets]
        actions_used = np.zeros(n, dtype=np.int64)
        while active.any():
            idx = np.flatnonzero(active)
            with th.no_grad():
                t = th.as_tensor(obs[idx], device=policy.device)
                logits = policy.get_distribution(t).distribution.logits.cpu().numpy()
            if masked:
                masks = np.stack([envs[i].unwrapped.action_masks() for i in idx])
                logits = np.where(masks, logits, -np.inf)
            acts = logits.argmax(axis=1)
            for k, i in enumerate(idx):
                o, _, term, trunc, info = envs[i].step(int(acts[k]))
                obs[i] = o
                actions_used[i] += 1
                if term or trunc:
                    active[i] = False
                    success[i] = info["outcome"] == "success"
        key = "masked" if masked else "plain"
        out[key] = float(success.mean())
        out[key + "_actions"] = float(actions_used[success].mean()) if success.any() else None
    return out


def run_imitation(cfg: dict, seed: int, expert_name: str, eval_envs: list) -> list[dict]:
    import torch as th
    from imitation.algorithms import bc
    from imitation.algorithms.dagger import ExponentialBetaSchedule, SimpleDAggerTrainer
    from imitation.data import rollout
    from imitation.util import logger as imitation_logger
    from stable_baselines3.common.vec_env import DummyVecEnv

    from hypodagger.policies import ExpertPolicy

    d = cfg["dagger"]
    rounds, episodes = d["rounds"], d["episodes_per_round"]
    sched = d.get("schedule", {"kind": "exponential", "p": 0.5})
    if sched.get("kind") != "exponential":
        die(f"dagger.schedule.kind = {sched.get('kind')!r}: this comparison runs the exponential schedule")
    th.manual_seed(seed)
    rng = np.random.default_rng(seed)
    venv = DummyVecEnv([lambda: make_env(cfg)])
    venv.seed(seed)
    expert = ExpertPolicy(venv, expert_name)
    quiet = imitation_logger.configure(folder=tempfile.mkdtemp(prefix="imitation-log-"), format_strs=[])
    trainer_bc = bc.BC(
        observation_space=venv.observation_space, action_space=venv.action_space, rng=rng, custom_logger=quiet
    )
    kwargs = {"log_rollouts_venv": None, "progress_bar": False}
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        dagger = SimpleDAggerTrainer(
            venv=venv,
            scratch_dir=scratch,
            expert_policy=expert,
            bc_trainer=trainer_bc,
            rng=rng,
            beta_schedule=ExponentialBetaSchedule(sched["p"]),
            custom_logger=quiet,
        )
        for r in range(rounds):
            t0 = time.perf_counter()
            dagger.train(1, rollout_round_min_episodes=episodes, rollout_round_min_timesteps=0, bc_train_kwargs=kwargs)
            secs = time.perf_counter() - t0
            labels = sum(len(t) for t in dagger._all_demos)
            t1 = time.perf_counter()
            ev = evaluate(trainer_bc.policy, cfg, eval_envs)
            rows.append(
                {
                    "side": "imitation", "learner": "MLP-32x32 (BC default)", "method": "dagger", "seed": seed,
                    "round": r, "labels": labels, "seconds": secs, "eval_seconds": time.perf_counter() - t1, **ev,
                }
            )
    # BC alone: expert roll-outs, the first L transitions after each round.
    labels = [row["labels"] for row in rows]
    th.manual_seed(seed)
    rng = np.random.default_rng(seed + 1_000_003)
    venv = DummyVecEnv([lambda: make_env(cfg)])
    venv.seed(seed + 1_000_003)
    expert = ExpertPolicy(venv, expert_name)
    t0 = time.perf_counter()
    trajs = rollout.generate_trajectories(
        expert, venv, rollout.make_sample_until(min_timesteps=labels[-1], min_episodes=1), rng=rng
    )
    transitions = rollout.flatten_trajectories(trajs)
    collect = time.perf_counter() - t0
    trainer = bc.BC(
        observation_space=venv.observation_space, action_space=venv.action_space, rng=rng, custom_logger=quiet
    )
    for r, n in enumerate(labels):
        t0 = time.perf_counter()
        trainer.set_demonstrations(transitions[:n])
        trainer.train(n_epochs=4, **kwargs)
        secs = time.perf_counter() - t0 + (collect if r == 0 else 0.0)
        t1 = time.perf_counter()
        ev = evaluate(trainer.policy, cfg, eval_envs)
        rows.append(
            {
                "side": "imitation", "learner": "MLP-32x32 (BC default)", "method": "bc", "seed": seed,
                "round": r, "labels": n, "seconds": secs, "eval_seconds": time.perf_counter() - t1, **ev,
            }
        )
    return rows


def run_hypodagger(cfg_path: str, cfg: dict, seeds: list[int], learner: dict, out: str) -> list[dict]:
    t0 = time.perf_counter()
    curve = hypodagger.dagger(out, config=cfg_path, seeds=seeds, learners=[learner], threads=1)
    wall = time.perf_counter() - t0
    rows = []
    total_rounds = sum(len(r["curve"]) for r in curve["runs"])
    for r in curve["runs"]:
        for m in r["curve"]:
            rows.append(
                {
                    "side": "hypodagger", "learner": learner["name"], "method": r["method"], "seed": r["seed"],
                    "round": m["round"], "labels": m["labels_total"], "seconds": wall / total_rounds,
                    "eval_seconds": None, "plain": m["eval"]["success_rate"], "masked": m["eval"]["success_rate"],
                    "plain_actions": m["eval"].get("mean_actions"), "selected": r["selected_round"] == m["round"],
                }
            )
    return rows


def summarise(rows: list[dict], rounds: int, expert_success: float | None) -> str:
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["side"], row["learner"], row["method"]), []).append(row)
    lines = [
        "| side | learner | method | final success (95% CI) | masked | labels | s / round |",
        "|---|---|---|---|---|---|---|",
    ]
    for (side, learner, method), rs in groups.items():
        last = [r for r in rs if r["round"] == rounds - 1]
        last.sort(key=lambda r: r["seed"])
        p, lo, hi = hypodagger.bootstrap([[r["plain"] for r in last]], reps=50_000, seed=7)
        pm, lom, him = hypodagger.bootstrap([[r["masked"] for r in last]], reps=50_000, seed=7)
        masked = "–" if side == "hypodagger" else f"{pm:.3f} ({lom:.3f}–{him:.3f})"
        labels = np.mean([r["labels"] for r in last])
        secs = np.mean([r["seconds"] + (r["eval_seconds"] or 0.0) for r in rs])
        lines.append(
            f"| {side} | {learner} | {method} | {p:.3f} ({lo:.3f}–{hi:.3f}) | {masked} | {labels:.0f} | {secs:.2f} |"
        )
    n = len({r["seed"] for r in rows})
    note = (
        f"\n{n} seeds; success on the last round ({rounds}) of each run, mean over seeds, "
        "95% stratified-bootstrap percentile interval (50,000 resamples, the statistics of "
        "`hypodagger report`). s / round: wall seconds per round, roll-ins + fit + evaluation "
        "(hypodagger: the run's wall time over its rounds, its test, validation and agreement "
        "evaluations included; imitation: train + the test evaluation).\n"
    )
    if expert_success is not None:
        note += f"The expert alone succeeds {expert_success:.3f} on the same protocol.\n"
    return "\n".join(lines) + "\n" + note


def plot(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["side"], row["learner"], row["method"]), []).append(row)
    for (side, learner, method), rs in sorted(groups.items()):
        by_round: dict[int, list[dict]] = {}
        for r in rs:
            by_round.setdefault(r["round"], []).append(r)
        xs = [np.mean([r["labels"] for r in v]) for _, v in sorted(by_round.items())]
        ys = [np.mean([r["plain"] for r in v]) for _, v in sorted(by_round.items())]
        ax.plot(xs, ys, marker="o", ms=3, ls="-" if method == "dagger" else "--", label=f"{side} {learner} {method}")
    ax.set_xlabel("expert labels")
    ax.set_ylabel("test success")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="runs/configs/dagger.toml", help="the DAgger config (default: %(default)s)")
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N on both sides (default: %(default)s)")
    ap.add_argument("--out", default="runs/out/imitation-compare", help="output folder (default: %(default)s)")
    ap.add_argument("--learners", default="MC-SVM,MC-MLP", help="hypodagger learners of the config (default: %(default)s)")
    ap.add_argument("--skip-hypodagger", action="store_true", help="only the imitation side")
    a = ap.parse_args()
    if a.seeds < 1:
        die(f"--seeds {a.seeds}: at least 1")
    cfg = load_config(a.config)
    by_name = {x["name"]: x for x in cfg.get("learners", [])}
    wanted = [s for s in a.learners.split(",") if s]
    for w in wanted:
        if w not in by_name:
            die(f"--learners {w}: not a learner of {a.config} (it has {', '.join(by_name)})")
    expert = cfg.get("expert", "info-gain")
    seeds = list(range(1, a.seeds + 1))
    if os.path.exists(os.path.join(a.out, "results.json")):
        die(f"--out {a.out}: holds a finished comparison; choose another folder")
    os.makedirs(a.out, exist_ok=True)
    rounds = cfg["dagger"]["rounds"]

    n = make_env(cfg).unwrapped.n_trials
    eval_envs = [make_env(cfg) for _ in range(n)]
    # The expert on the same protocol (a check that the trials are the loop's).
    wins = 0
    for i in range(n):
        env = eval_envs[i]
        _, info = env.reset(options={"trial": i})
        if info["outcome"] is not None:
            wins += info["outcome"] == "success"
            continue
        while True:
            act = env.unwrapped.expert_action(expert)
            if act is None:
                act = int(np.flatnonzero(env.unwrapped.action_masks())[0])
            _, _, term, trunc, info = env.step(act)
            if term or trunc:
                wins += info["outcome"] == "success"
                break
    expert_success = wins / n

    rows: list[dict] = []
    if not a.skip_hypodagger:
        for w in wanted:
            t0 = time.perf_counter()
            rows += run_hypodagger(a.config, cfg, seeds, by_name[w], os.path.join(a.out, "hypodagger", w))
            print(f"hypodagger {w}: {len(seeds)} seeds in {time.perf_counter() - t0:.1f}s", flush=True)
    for s in seeds:
        t0 = time.perf_counter()
        rows += run_imitation(cfg, s, expert, eval_envs)
        print(f"imitation seed {s}: {time.perf_counter() - t0:.1f}s", flush=True)

    meta = {
        "config": a.config, "seeds": seeds, "expert": expert, "expert_success": expert_success,
        "hypodagger": hypodagger.BUILD, "python": sys.version.split()[0],
    }
    import gymnasium
    import imitation
    import torch

    meta.update({"imitation": imitation.__version__, "torch": torch.__version__, "gymnasium": gymnasium.__version__})
    write_atomic(os.path.join(a.out, "summary.md"), summarise(rows, rounds, expert_success).encode())
    plot(rows, os.path.join(a.out, "curves.png"))
    write_atomic(os.path.join(a.out, "results.json"), json.dumps({"meta": meta, "rows": rows}, indent=1).encode())
    print(open(os.path.join(a.out, "summary.md"), encoding="utf-8").read())


if __name__ == "__main__":
    main()
