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
