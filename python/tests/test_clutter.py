"""hypodagger/Clutter-v0: Gymnasium's checker, seeded determinism, the
protocol's trials against the Rust table, experts, masks, pictures."""

import os
import re
import subprocess

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hypodagger

SMALL_TOML = """name = "py-clutter"
[demos]
episodes = 1
[protocol]
placements = 2
layouts = 2
[table]
agents = []
experts = ["info-gain"]
"""


@pytest.fixture(scope="module")
def clutter_table(tmp_path_factory):
    """(config path, table.json) of `hypodagger table --env clutter`."""
    import json

    d = tmp_path_factory.mktemp("clutter")
    cfg = d / "c.toml"
    cfg.write_text(SMALL_TOML)
    out = d / "out"
    subprocess.run(
        [os.environ["HYPODAGGER_BIN"], "table", "--quiet", "--env", "clutter", "--config", str(cfg), "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return cfg, json.loads((out / "table.json").read_text())


def test_gymnasium_checker_passes():
    env = gym.make("hypodagger/Clutter-v0", render_mode="rgb_array", objects=4)
    assert env.observation_space.shape == (4, 5, 3, 3) and env.action_space.n == 20
    check_env(env.unwrapped, skip_render_check=False)


def test_the_same_seed_gives_the_same_episode():
    def play(seed):
        env = gym.make("hypodagger/Clutter-v0")
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        while True:
            a = int(np.flatnonzero(env.unwrapped.action_masks())[-1])
            obs, r, term, trunc, info = env.step(a)
            trace.append(obs)
            if term or trunc:
                return trace, r, info

    a, ra, ia = play(4)
    b, rb, ib = play(4)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b)) and (ra, ia) == (rb, ib)


def test_the_protocol_trials_are_the_rust_tables(clutter_table):
    """info-gain, played from Python on each trial with every detection
    offered, ends each trial as the CLI's table of the same config records."""
    cfg, table = clutter_table
    rust = {(t["pose_index"], t["start_index"]): (t["success"], t["actions"]) for t in table["trials"]}
    env = gym.make("hypodagger/Clutter-v0", config=str(cfg), objects=64).unwrapped
    assert env.n_trials == len(rust) == 4
    assert not env.reads_truth("info-gain") and not env.reads_truth("lookahead")
    assert env.reads_truth("oracle") and env.reads_truth("target-blind")
    mine = {}
    for t in range(env.n_trials):
        _, info = env.reset(options={"trial": t})
        key = (info["placement_index"], info["layout_index"])
        while True:
            a = env.expert_action("info-gain")
            assert a is not None, "with every detection offered, info-gain's action is in the space"
            assert env.action_masks()[a], "the expert's action is feasible"
            _, r, term, trunc, info = env.step(a)
            if term or trunc:
                mine[key] = (info["outcome"] == "success", info["actions"])
                assert r == (1.0 if info["outcome"] == "success" else 0.0)
                break
    assert mine == rust


def test_an_env_may_move_between_threads(on_another_thread):
    """An env made here steps, asks its expert and is dropped on another
    thread (an unsendable core panicked there, and leaked where dropped)."""
    env = gym.make("hypodagger/Clutter-v0", objects=3).unwrapped
    env.reset(seed=2)

    def act(e):
        a = e.expert_action("info-gain")
        e.step(a if a is not None else int(np.flatnonzero(e.action_masks())[0]))

    box = [env]
    del env
    assert on_another_thread(box, act) == []


def test_masks_slots_and_bad_input():
    env = gym.make("hypodagger/Clutter-v0", objects=3).unwrapped
    obs, info = env.reset(seed=2)
    m = env.action_masks()
    assert m.shape == (15,) and m.dtype == np.bool_ and m.any()
    # Slots beyond the detections are zeros and masked out.
    for k in range(min(3, info["detections"]), 3):
        assert not obs[k].any() and not m[5 * k : 5 * k + 5].any()
    if not m.all():
        a = int(np.flatnonzero(~m)[0])
        _, _, _, _, step = env.step(a)
        assert not step["legal"] and step["actions"] == 1
    with pytest.raises(ValueError, match="action 15"):
        env.step(15)
    with pytest.raises(ValueError, match="objects = 0"):
        gym.make("hypodagger/Clutter-v0", objects=0)
    with pytest.raises(ValueError, match="clutter.max_actions"):
        gym.make("hypodagger/Clutter-v0", clutter={"max_actions": 0})
    with pytest.raises(ValueError, match="not a clutter expert"):
        env.expert_action("optimal")


def test_rgb_array_hides_the_scene_unless_asked():
    env = gym.make("hypodagger/Clutter-v0", render_mode="rgb_array")
    env.reset(seed=3)
    belief = env.render()
    full = gym.make("hypodagger/Clutter-v0", render_mode="rgb_array", render_truth=True)
    full.reset(seed=3)
    truth = full.render()
    assert belief.shape == truth.shape and belief.dtype == np.uint8
    # The scene from above (top-left panel) is blank without the truth: only
    # its grey and the robot's two bases (dark squares) are drawn there.
    def colours(img):
        return {tuple(c) for c in img[32:272, 10:330].reshape(-1, 3)}

    assert colours(belief) <= {(235, 235, 235), (40, 40, 40)}
    assert len(colours(truth)) > 10


def test_render_ansi_names_every_slot():
    env = gym.make("hypodagger/Clutter-v0", render_mode="ansi", objects=4)
    _, info = env.reset(seed=1)
    head, *slots = env.render().splitlines()
    assert head.startswith(f"{info['detections']} detections, ")
    assert len(slots) == min(4, info["detections"]) > 0
    # Every slot is named, the clusters perception left unnamed (those that
    # cannot be the keys) included: one of the models in envs/assets/objects.toml.
    models = {"cereal-box", "juice-box", "book", "tea-box", "mug", "cheese", "soap", "can", "bottle", "keys"}
    for k, line in enumerate(slots):
        m = re.fullmatch(rf"slot {k}: (\S+) at x (-?\d+\.\d\d) z (-?\d+\.\d\d)", line)
        assert m and m.group(1) in models, line


def _turned(patch, facing):
    """A ``(k, k)`` table-frame template (rows z, columns x offsets) read
    so that push direction ``facing`` (0 +x, 1 +z, 2 -x, 3 -z) is ahead:
    cell (side s, ahead f) is the table's offset (x, z) = (f, s), (-s, f),
    (-f, -s), (s, -f) by facing, written out here cell by cell."""
    k = patch.shape[0]
    h = k // 2
    out = np.empty_like(patch)
    for s in range(-h, h + 1):
        for f in range(-h, h + 1):
            dx, dz = [(f, s), (-s, f), (-f, -s), (s, -f)][facing]
            out[s + h, f + h] = patch[dz + h, dx + h]
    return out


def test_candidate_features_are_each_actions_template_and_what_it_is():
    """obs="candidates": on the same episode as the templates' env, every
    feasible action's row is its slot's template (a push's turned to its own
    direction, never mirrored), its primitive marked, an arm, and memory
    flags; an infeasible action's row is zeros."""
    plain = gym.make("hypodagger/Clutter-v0", objects=4).unwrapped
    cand = gym.make("hypodagger/Clutter-v0", objects=4, obs="candidates").unwrapped
    names = cand.candidate_names
    assert names == plain.candidate_names and len(names) == len(set(names)) == 50
    assert cand.observation_space.shape == (20, 50)
    at = {n: i for i, n in enumerate(names)}
    t, _ = plain.reset(seed=5)
    c, _ = cand.reset(seed=5)
    seen = set()
    for _ in range(6):
        m = cand.action_masks()
        assert np.array_equal(m, plain.action_masks())
        assert c.shape == (20, 50) and c.dtype == np.float32
        for a in range(20):
            row = c[a]
            if not m[a]:
                assert not row.any(), f"action {a} is infeasible: zeros"
                continue
            slot, p = divmod(a, 5)
            want = t[slot] if p == 0 else np.stack([_turned(ch, p - 1) for ch in t[slot]])
            assert np.array_equal(row[: want.size], want.reshape(-1)), f"action {a}'s template"
            assert (row[at["pick"]], row[at["push"]]) == ((1.0, 0.0) if p == 0 else (0.0, 1.0))
            assert row[at["arm"]] in (0.0, 1.0)
            assert row[at["pushed-again"]] in (0.0, 1.0) and row[at["pushed-back"]] in (0.0, 1.0)
            seen.add(p)
        a = cand.expert_action("info-gain")
        if a is None:
            break
        t, _, term, trunc, _ = plain.step(a)
        c, _, term_c, trunc_c, _ = cand.step(a)
        assert (term, trunc) == (term_c, trunc_c)
        if term or trunc:
            break
    assert 0 in seen and seen & {1, 2, 3, 4}, "a pick and a push were checked"
    with pytest.raises(ValueError, match='obs = "maps"'):
        gym.make("hypodagger/Clutter-v0", obs="maps")


def test_the_oracles_prices_are_least_at_its_own_action():
    """expert_q("oracle"): prices only feasible actions, and its own action
    is priced and the cheapest, in every state of an episode it plays; an
    expert that prices nothing is a ValueError."""
    env = gym.make("hypodagger/Clutter-v0", objects=64).unwrapped
    env.reset(seed=7)
    priced = 0
    for _ in range(8):
        q = env.expert_q("oracle")
        m = env.action_masks()
        assert q.shape == m.shape and q.dtype == np.float64
        assert not np.isfinite(q[~m]).any(), "an infeasible action is priced"
        a = env.expert_action("oracle")
        assert a is not None and np.isfinite(q[a]) and q[a] == np.nanmin(q)
        priced += int(np.isfinite(q).sum())
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert priced >= 2
    env.reset(seed=7)
    with pytest.raises(ValueError, match="prices no action"):
        env.expert_q("info-gain")
