"""The Minesweeper env from Python: Gymnasium's own checker, seeded
determinism, masks, the protocol's trials, experts, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hypodagger

SMALL = {"board": {"rows": 8, "cols": 8, "max_actions": 30}, "protocol": {"poses": 3, "starts": 2}}


def make(**kw):
    return gym.make("hypodagger/Minesweeper-v0", **{**SMALL, **kw})


def test_gymnasium_checker_passes():
    check_env(make().unwrapped, skip_render_check=False)


def test_the_default_is_the_cli_default():
    env = gym.make("hypodagger/Minesweeper-v0").unwrapped
    assert env._core.board == (10, 10)
    assert env.observation_space.shape == (8, 1, 3, 3)
    assert "rows = 10" in hypodagger.default_config()


def play(env, seed, policy):
    obs, info = env.reset(seed=seed)
    trace = [obs.copy()]
    while True:
        obs, r, term, trunc, info = env.step(policy(env))
        trace.append(obs.copy())
        if term or trunc:
            return trace, r, info


def first_legal(env):
    return int(np.flatnonzero(env.unwrapped.action_masks())[0])


def test_the_same_seed_gives_the_same_episode():
    a, ra, ia = play(make(), 7, first_legal)
    b, rb, ib = play(make(), 7, first_legal)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert (ra, ia) == (rb, ib)
    c, _, _ = play(make(), 8, first_legal)
    assert len(c) != len(a) or any(not np.array_equal(x, y) for x, y in zip(a, c))


def test_masks_name_the_moves_on_the_board():
    env = make().unwrapped
    env.reset(seed=3)
    mask = env.action_masks()
    assert mask.dtype == np.bool_ and mask.shape == (8,)
    assert mask.any()
    # An action off the board moves nothing and spends one action.
    off = [a for a in range(8) if not mask[a]]
    if off:
        before = env.render() if env.render_mode else env._core.render_ansi()
        obs, r, term, trunc, info = env.step(off[0])
        assert not info["legal"] and info["actions"] == 1 and not term
        assert env._core.render_ansi() == before


def test_off_board_actions_run_out_the_budget():
    env = make(board={"rows": 8, "cols": 8, "max_actions": 5}).unwrapped
    for seed in range(20):
        env.reset(seed=seed)
        off = [a for a in range(8) if not env.action_masks()[a]]
        if off:
            break
    steps = 0
    while True:
        _, r, term, trunc, info = env.step(off[0])
        steps += 1
        if term or trunc:
            break
    assert (steps, trunc, info["failure"], r) == (5, True, "budget", 0.0)


@pytest.mark.parametrize("agent,expert", [("info-gain", "info-gain"), ("HP", "heuristic")])
def test_the_protocol_trials_are_the_rust_tables(small_table, agent, expert):
    """Each trial, played by the expert from Python, ends as the CLI's table
    of the same config records it (HP is the heuristic expert)."""
    cfg, table = small_table
    rust = {
        (t["pose_index"], t["start_index"]): (t["success"], t["actions"])
        for t in table["trials"]
        if t["agent"] == agent
    }
    env = gym.make("hypodagger/Minesweeper-v0", config=str(cfg)).unwrapped
    assert env.n_trials == len(rust) == 6
    mine = {}
    for t in range(env.n_trials):
        _, start = env.reset(seed=0, options={"trial": t})
        key = (start["pose_index"], start["start_index"])
        while True:
            a = env.expert_action(expert)
            assert a is not None
            _, r, term, trunc, info = env.step(a)
            if term or trunc:
                assert r == (1.0 if info["outcome"] == "success" else 0.0)
                mine[key] = (info["outcome"] == "success", info["actions"])
                break
    assert mine == rust


def test_the_oracle_never_fails():
    env = make().unwrapped
    for seed in range(5):
        _, r, info = play(env, seed, lambda e: e.unwrapped.expert_action("oracle"))
        assert info["outcome"] == "success" and r == 1.0


def test_an_env_may_move_between_threads(on_another_thread):
    """An env made here steps, asks its expert and is dropped on another
    thread (an unsendable core panicked there, and leaked where dropped)."""
    env = make().unwrapped
    env.reset(seed=1)
    box = [env]
    del env
    assert on_another_thread(box, lambda e: e.step(e.expert_action("oracle"))) == []


def test_bad_input_is_an_exception_with_the_clis_message():
    with pytest.raises(ValueError, match="board.rows"):
        gym.make("hypodagger/Minesweeper-v0", board={"rows": 0})
    with pytest.raises(ValueError, match="unknown field"):
        gym.make("hypodagger/Minesweeper-v0", boards={"rows": 8})
    with pytest.raises(ValueError, match="cannot read"):
        gym.make("hypodagger/Minesweeper-v0", config="/no/such/file.toml")
    with pytest.raises(TypeError):
        gym.make("hypodagger/Minesweeper-v0", config=3)
    env = make().unwrapped
    with pytest.raises(ValueError, match="call reset"):
        env.step(0)
    env.reset(seed=1)
    with pytest.raises(ValueError, match="must be 0 to 7"):
        env.step(9)
    with pytest.raises(ValueError, match="not a minesweeper expert"):
        env.expert_action("nobody")
    with pytest.raises(ValueError, match="trial"):
        env.reset(options={"trial": 10_000})
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"pose": 1})
    with pytest.raises(ValueError, match="action_cost"):
        make(action_cost=-1.0)


def test_render_ansi_draws_the_board():
    env = make(render_mode="ansi").unwrapped
    env.reset(seed=2)
    text = env.render()
    assert text.count("\n") == 8 and "@" in text


def test_no_seeded_reset_returns_a_finished_episode():
    env = gym.make("hypodagger/Minesweeper-v0").unwrapped
    # About 0.5% of the default board's starts name the pose on their own.
    for seed in range(600):
        _, info = env.reset(seed=seed)
        assert info["outcome"] is None, seed
        assert info["hypotheses"] > 1


def test_the_optimal_experts_q_is_minimal_at_its_action():
    env = gym.make("hypodagger/Minesweeper-v0", board={"rows": 6, "cols": 6, "max_actions": 30}).unwrapped
    for seed in range(5):
        env.reset(seed=seed)
        while True:
            q = env.expert_q("optimal")
            a = env.expert_action("optimal")
            mask = env.action_masks()
            assert np.array_equal(~np.isnan(q), mask), "priced exactly on the board"
            assert q[a] == np.nanmin(q)
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
    with pytest.raises(ValueError, match="no cost-to-go"):
        env.reset(seed=0)
        env.expert_q("info-gain")


DIRS = [(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)]


def test_maps_pass_the_checker_and_hold_the_templates():
    check_env(make(obs="maps").unwrapped, skip_render_check=True)
    rows, cols = 8, 8
    tm, mp = make(), make(obs="maps")
    assert mp.observation_space.shape == (5, rows, cols)
    assert mp.unwrapped.map_channels == ["inverse_distance", "coverage", "probability", "opened", "agent"]
    rng = np.random.default_rng(5)
    for seed in range(6):
        (ot, _), (om, _) = tm.reset(seed=seed), mp.reset(seed=seed)
        while True:
            idt, cover, prob, opened, agent = om
            # Channels against each other: one agent cell, opened; coverage
            # is where some pose is (probability > 0), inverse distance 1 there.
            assert agent.sum() == 1.0
            r, c = np.argwhere(agent == 1.0)[0]
            assert opened[r, c] == 1.0
            assert np.array_equal(cover, (prob > 0).astype(np.float32))
            assert np.all(idt[cover == 1.0] == 1.0) and np.all(idt[cover == 0.0] < 1.0)
            # The paper's 3 x 3 template of each neighbour is the whole-board
            # inverse-distance map read around it (padding off the board).
            padded = np.pad(idt, 2, constant_values=0.0)
            for k, (dr, dc) in enumerate(DIRS):
                nr, nc = r + dr, c + dc
                if 0 <= nr < rows and 0 <= nc < cols:
                    np.testing.assert_allclose(ot[k, 0], padded[nr + 1 : nr + 4, nc + 1 : nc + 4], rtol=1e-6)
            legal = np.flatnonzero(tm.unwrapped.action_masks())
            a = int(legal[rng.integers(len(legal))])
            ot, _, t1, u1, _ = tm.step(a)
            om, _, t2, u2, _ = mp.step(a)
            assert (t1, u1) == (t2, u2)
            if t1 or u1:
                break
    with pytest.raises(ValueError, match='obs = "pixels"'):
        make(obs="pixels")


def test_rgb_array_is_figure_one_and_the_truth_only_when_asked():
    env = make(render_mode="rgb_array")
    env.reset(seed=2)
    belief = env.render()
    assert belief.dtype == np.uint8 and belief.ndim == 3 and belief.shape[2] == 3
    truth = make(render_mode="rgb_array", render_truth=True)
    truth.reset(seed=2)
    full = truth.render()
    # One more panel of 8 cells of 28 px and a 20 px gap; the same height.
    assert full.shape[0] == belief.shape[0] and full.shape[1] - belief.shape[1] == 8 * 28 + 20
    # The board panel is the same picture in both.
    assert np.array_equal(full[:, : 20 + 8 * 28], belief[:, : 20 + 8 * 28])
    check_env(env.unwrapped, skip_render_check=False)


def test_experts_move_as_the_cli_traces_them(small_table):
    """`hypodagger episode --agent E --seed s` and E asked from Python on
    the same episode visit the same cells, step by step."""
    import json
    import os
    import subprocess

    cfg, _ = small_table
    env = gym.make("hypodagger/Minesweeper-v0", config=str(cfg)).unwrapped
    for agent in ["info-gain", "heuristic", "oracle"]:
        for seed in range(4):
            out = subprocess.run(
                [os.environ["HYPODAGGER_BIN"], "episode", "--config", str(cfg), "--agent", agent, "--seed", str(seed)],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            lines = [json.loads(x) for x in out.splitlines() if x.strip()]
            cli = [(x["row"], x["col"]) for x in lines if x["type"] == "action"]
            header = lines[0]
            _, info = env.reset(options={"episode": seed})
            assert info["cell"] == (header["start"]["row"], header["start"]["col"])
            mine = []
            while info["outcome"] is None:
                a = env.expert_action(agent)
                if a is None:
                    break
                _, _, _, _, info = env.step(a)
                mine.append(info["cell"])
            assert mine == cli, (agent, seed)
