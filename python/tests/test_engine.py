"""The DAgger engine from Python writes the folder the CLI writes."""

import os
import subprocess

import pytest

import hypodagger

DAGGER_TOML = """name = "py-dagger"
seeds = [1, 2]
heldout_episodes = 5
[board]
rows = 8
cols = 8
max_actions = 30
[dagger]
rounds = 3
episodes_per_round = 3
[protocol]
poses = 3
starts = 2
[validation]
poses = 2
starts = 2
[[learners]]
name = "MC-LR"
decoder = "MC"
model = { type = "logistic" }
"""

FILES = ["config.toml", "curve.json", "curve.csv", "summary.json"]


def test_the_python_run_is_the_clis_byte_for_byte(tmp_path):
    cfg = tmp_path / "d.toml"
    cfg.write_text(DAGGER_TOML)
    curve = hypodagger.dagger(tmp_path / "py", config=str(cfg), threads=2)
    assert {r["learner"] for r in curve["runs"]} == {"MC-LR"}
    subprocess.run(
        [os.environ["HYPODAGGER_BIN"], "dagger", "--quiet", "--config", str(cfg), "--out", str(tmp_path / "cli")],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    compared = 0
    for f in FILES:
        if (tmp_path / "cli" / f).exists():
            assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f
            compared += 1
    assert compared >= 3
    # Resuming a finished run: nothing runs, nothing changes.
    before = (tmp_path / "py" / "curve.json").read_bytes()
    hypodagger.dagger(tmp_path / "py", config=str(cfg), resume=True)
    assert (tmp_path / "py" / "curve.json").read_bytes() == before


def test_bad_dagger_input_is_a_value_error_and_writes_nothing(tmp_path):
    with pytest.raises(ValueError, match="dagger.rounds"):
        hypodagger.dagger(tmp_path / "x", dagger={"rounds": 0})
    with pytest.raises(ValueError, match="no person to ask"):
        hypodagger.dagger(tmp_path / "y", expert="human", heldout_episodes=0, dagger={"rounds": 2, "baseline": False})
    with pytest.raises(ValueError, match="threads = 0"):
        hypodagger.dagger(tmp_path / "z", threads=0)
    assert not any(tmp_path.iterdir())


class NearestCentroid:
    """A learner written in Python: the class whose mean template is nearest."""

    def __init__(self, seed):
        self.seed = seed

    def fit(self, X, y):
        import numpy as np

        self.classes_ = np.unique(y)
        self.centres = np.stack([X[y == k].mean(axis=0) for k in self.classes_])
        return self

    def decision_function(self, X):
        return -((X[:, None, :] - self.centres[None]) ** 2).sum(axis=2)


def test_a_python_learner_runs_in_the_rust_loop_with_checkpoints_and_curves(tmp_path):
    hypodagger.register_learner("centroid", NearestCentroid)
    learners = [{"name": "MC-centroid", "decoder": "MC", "model": {"type": "external", "name": "centroid"}}]
    cfg = tmp_path / "d.toml"
    cfg.write_text(DAGGER_TOML.split("[[learners]]")[0])
    curve = hypodagger.dagger(tmp_path / "run", config=str(cfg), learners=learners, threads=2)
    runs = curve["runs"]
    assert {(r["learner"], r["method"]) for r in runs} == {("MC-centroid", "dagger"), ("MC-centroid", "bc")}
    for r in runs:
        assert len(r["curve"]) == 3
        labels = [m["labels_total"] for m in r["curve"]]
        assert labels == sorted(labels) and labels[0] > 0
        assert all(0.0 <= m["eval"]["success_rate"] <= 1.0 for m in r["curve"])
    models = list((tmp_path / "run" / "models").rglob("*.pkl"))
    assert models, "the selected models are pickled"
    # The same run again is the same, byte for byte (the loop's seeds reach the learner).
    again = hypodagger.dagger(tmp_path / "again", config=str(cfg), learners=learners, threads=1)
    assert again == curve
    # A config naming a learner nobody registered is refused before any work.
    with pytest.raises(ValueError, match='model.name = "nobody"'):
        hypodagger.dagger(
            tmp_path / "none",
            config=str(cfg),
            learners=[{"name": "X", "decoder": "MC", "model": {"type": "external", "name": "nobody"}}],
        )
    assert not (tmp_path / "none").exists()


INTERRUPTED_RUN = """
import sys, time
import numpy as np
import hypodagger

class SlowCentroid:
    # The nearest-centroid learner, a fifth of a second per fit (time.sleep
    # lets the GIL go, as a torch fit would).
    def __init__(self, seed):
        self.seed = seed
    def fit(self, X, y):
        time.sleep(0.2)
        self.classes_ = np.unique(y)
        self.centres = np.stack([X[y == k].mean(axis=0) for k in self.classes_])
        return self
    def decision_function(self, X):
        return -((X[:, None, :] - self.centres[None]) ** 2).sum(axis=2)

hypodagger.register_learner("slow-centroid", SlowCentroid)
learners = [{"name": "MC-slow", "decoder": "MC", "model": {"type": "external", "name": "slow-centroid"}}]
hypodagger.dagger(sys.argv[1], config=sys.argv[2], learners=learners, threads=1, resume=sys.argv[3] == "resume")
print("finished")
"""


def test_ctrl_c_stops_after_checkpointed_rounds_and_resume_gives_the_same_run(tmp_path):
    import signal
    import sys
    import time

    cfg = tmp_path / "d.toml"
    cfg.write_text(DAGGER_TOML.split("[[learners]]")[0].replace("rounds = 3", "rounds = 6").replace("[1, 2]", "[1]"))
    script = tmp_path / "run.py"
    script.write_text(INTERRUPTED_RUN)
    out = tmp_path / "run"
    ckpt = tmp_path / "run.partial" / "checkpoints" / "MC-slow" / "seed1-dagger.ckpt"
    # The run gets Ctrl-C's default disposition whatever this process
    # inherited: started in the background of a non-interactive shell (a CI
    # runner's `cmd &`), SIGINT arrives ignored, Python then installs no
    # handler, and the signal would never reach the run.
    p = subprocess.Popen(
        [sys.executable, str(script), str(out), str(cfg), "new"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    while not ckpt.exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert ckpt.exists(), "the first round was checkpointed"
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode != 0 and "finished" not in stdout, stdout
    assert "KeyboardInterrupt: interrupted: finished rounds are checkpointed in" in stderr, stderr
    assert "resume=True" in stderr
    # The CLI's interrupted folder: DIR.partial/ with the checkpoints, no DIR.
    assert not out.exists() and ckpt.exists()
    # Resumed (the Python learner's pickled models reload through the
    # registry), the run equals one never interrupted, byte for byte.
    r = subprocess.run([sys.executable, str(script), str(out), str(cfg), "resume"], capture_output=True, text=True)
    assert r.returncode == 0 and "finished" in r.stdout, r.stderr
    whole = tmp_path / "whole"
    r = subprocess.run([sys.executable, str(script), str(whole), str(cfg), "new"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for f in FILES:
        if (whole / f).exists():
            assert (out / f).read_bytes() == (whole / f).read_bytes(), f


SWEEP_SPEC = """name = "py-sweep"
command = "table"
config = "c.toml"
seeds = [1, 2]
[grid]
"features.size" = [3, 5]
"""


def test_table_sweep_and_report_from_python_are_the_clis(tmp_path, small_table):
    import json

    cfg, cli_table = small_table
    # The table: the same numbers as `hypodagger table` on the same config.
    # (Not byte for byte: the fits' seconds are in it.)
    py = hypodagger.table(cfg, out=tmp_path / "t")
    assert [(r["agent"], r["successes"], r["mean_actions"]) for r in py["rows"]] == [
        (r["agent"], r["successes"], r["mean_actions"]) for r in cli_table["rows"]
    ]
    # A sweep and its report, into folders the CLI would write.
    (tmp_path / "c.toml").write_text(cfg.read_text())
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP_SPEC)
    s = hypodagger.sweep(spec, out=tmp_path / "sw", workers=2)
    assert s["jobs"] == json.loads((tmp_path / "sw" / "jobs.json").read_text())
    assert len(s["jobs"]["jobs"]) == 4, s["jobs"]
    rep = hypodagger.report(tmp_path / "sw", reps=200)
    assert (tmp_path / "sw" / "report.md").exists() and rep
    subprocess.run(
        [os.environ["HYPODAGGER_BIN"], "report", "--reps", "200", str(tmp_path / "sw")],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    assert json.loads((tmp_path / "sw" / "report.json").read_text()) == rep
    # Bad input: the CLI's message as a ValueError, nothing written.
    with pytest.raises(ValueError, match="board.rows = 0"):
        hypodagger.table(board={"rows": 0}, out=tmp_path / "bad")
    with pytest.raises(ValueError, match="--workers"):
        hypodagger.sweep(spec, out=tmp_path / "bad2", workers=0)
    with pytest.raises(TypeError, match="workers"):
        hypodagger.sweep(spec, out=tmp_path / "bad3", workers="2")
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad2").exists()
