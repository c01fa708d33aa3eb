"""hypodagger's experts as policies of HumanCompatibleAI's ``imitation``.

``ExpertPolicy(venv, "info-gain")`` is an ``imitation`` ``NonTrainablePolicy``
(a Stable-Baselines3 policy) whose action for environment ``i`` of the
vectorised env ``venv`` is what the expert takes in that env's current
state, so ``SimpleDAggerTrainer(venv=venv, expert_policy=ExpertPolicy(venv),
…)`` and ``rollout.generate_trajectories`` run on hypodagger's envs
unchanged::

    from stable_baselines3.common.vec_env import DummyVecEnv
    from hypodagger.policies import ExpertPolicy
    venv = DummyVecEnv([lambda: gym.make("hypodagger/Minesweeper-v0")])
    expert = ExpertPolicy(venv, "info-gain")

The expert reads the env's belief (and, for the oracle alone, which
declares it in ``reads_truth``, the hidden structure), not the observation
it is handed: the observation is checked to be the env's current one, so a
policy asked about a state the env is not in is an error, never a wrong
label. Where the expert declines (no action it would take), the first
action on the board is returned and ``declined`` counts it.

Importing this module imports ``imitation`` (and torch); ``import
hypodagger`` does not.
"""

from __future__ import annotations

import numpy as np
from imitation.policies.base import NonTrainablePolicy


class ExpertPolicy(NonTrainablePolicy):
    """Expert ``name`` (info-gain, heuristic, oracle, optimal) of each env of
    ``venv`` (an SB3 ``VecEnv`` whose envs are hypodagger envs, or a list of
    such envs) as an ``imitation`` policy."""

    def __init__(self, venv, name: str = "info-gain"):
        envs = list(venv.envs) if hasattr(venv, "envs") else list(venv)
        if not envs:
            raise ValueError("venv: no envs")
        self._envs = [e.unwrapped for e in envs]
        for i, e in enumerate(self._envs):
            if not hasattr(e, "expert_action"):
                raise TypeError(f"venv env {i}: {type(e).__name__} is not a hypodagger env")
        super().__init__(envs[0].observation_space, envs[0].action_space)
        self.name = name
        #: Whether the expert reads the hidden truth (the oracle only).
        self.reads_truth = self._envs[0].reads_truth(name)
        #: How often the expert declined and the first legal action was taken.
        self.declined = 0
        #: Expert actions given (labels, where imitation asks in every state).
        self.calls = 0

    def _act(self, i: int, obs: np.ndarray) -> int:
        env = self._envs[i]
        last = getattr(env, "_last_obs", None)
        if last is None or not np.array_equal(last, obs):
            raise RuntimeError(
                f"ExpertPolicy: asked about an observation that is not env {i}'s current one; "
                "the expert acts in the env's state, so ask it right after the env's reset or step"
            )
        self.calls += 1
        a = env.expert_action(self.name)
        if a is None:
            self.declined += 1
            a = int(np.flatnonzero(env.action_masks())[0])
        return int(a)

    def _predict(self, obs, deterministic: bool = False):
        import torch as th

        batch = obs.detach().cpu().numpy()
        if len(batch) != len(self._envs):
            raise RuntimeError(
                f"ExpertPolicy: {len(batch)} observations for {len(self._envs)} envs; "
                "it answers for the whole vectorised env at once"
            )
        acts = np.array([self._act(i, o) for i, o in enumerate(batch)], dtype=np.int64)
        return th.as_tensor(acts, device=self.device)

    def _choose_action(self, obs):
        # Only _predict is used (it needs each observation's env); one env: that one.
        if len(self._envs) != 1:
            raise RuntimeError("ExpertPolicy: _choose_action is only defined for one env")
        return self._act(0, obs)
