"""Gymnasium environments as trajectory tasks (``kind = "gymnasium"``, the extra ``evopolctl[gym]``).

The policy is open loop, as in the paper's trajectory tasks: one spline per action dimension
over the episode's time, t = k / (steps - 1) at step k, its value in [0, 1] mapped linearly
onto the action space's [low, high]. An episode's return R becomes the positive reward PoWER
needs as

    reward = exp((R - return_target) / return_scale),

1 at the target, e times more per ``return_scale`` above it, never below ``failure_reward``
(and the exponent is capped so that no return overflows). Each episode is reset with the
rollout's seed, which the loop draws from the run's seed and the rollout's index, so resume
and any worker count replay the same episodes.
"""

from __future__ import annotations

import math

import numpy as np

from evopolctl.config import GymnasiumTaskParams
from evopolctl.errors import BadInput
from evopolctl.execution import Outcome
from evopolctl.policy import SplinePolicy
from evopolctl.tasks.function import positive_reward

#: Largest exponent of the reward: exp(700) is still a float.
MAX_LOG_REWARD = 700.0


class GymEnvError(BadInput):
    """An environment that cannot be made or driven by an open-loop spline policy."""


def reward_of_return(episode_return: float, target: float, scale: float, floor: float) -> float:
    """exp((R - target) / scale), at least ``floor`` and finite (docs/tasks.md)."""
    return max(positive_reward(min((episode_return - target) / scale, MAX_LOG_REWARD)), floor)


class GymnasiumEpisodes:
    """Open-loop episodes of one Gymnasium environment (made once, reset per rollout).

    Parameters
    ----------
    params : GymnasiumTaskParams

    Raises
    ------
    GymEnvError
        gymnasium is not installed, the id is unknown, the environment cannot be made with
        ``env_kwargs``, its action space is not a finite box, or it has no episode length or
        reward threshold and the file sets none.
    """

    cyclic = False

    def __init__(self, params: GymnasiumTaskParams):
        try:
            import gymnasium
        except ImportError:
            raise GymEnvError('task.kind = "gymnasium" needs the optional extra: pip install "evopolctl[gym]"') from None
        limit = {} if params.steps is None else {"max_episode_steps": params.steps}
        try:
            self.env = gymnasium.make(params.env, **limit, **params.env_kwargs)
        except Exception as exc:  # unknown id, bad kwargs, a missing dependency of the environment
            raise GymEnvError(f"task.env {params.env!r}: cannot make it: {type(exc).__name__}: {exc}") from None
        space, spec = self.env.action_space, self.env.spec
        if not isinstance(space, gymnasium.spaces.Box) or len(space.shape) != 1 or not (
                np.isfinite(space.low).all() and np.isfinite(space.high).all()):
            raise GymEnvError(f"task.env {params.env!r}: its action space {space} is not a 1-D box with finite "
                              "bounds, which an open-loop spline per action dimension needs")
        self.steps = params.steps or (spec.max_episode_steps if spec else None)
        if not self.steps:
            raise GymEnvError(f"task.steps: {params.env!r} has no max_episode_steps; set the episode length")
        target = params.return_target if params.return_target is not None else (spec.reward_threshold if spec else None)
        if target is None:
            raise GymEnvError(f"task.return_target: {params.env!r} has no reward_threshold; set the return at "
                              "which the reward is 1")
        self.target = float(target)
        self.scale = params.return_scale or (abs(self.target) / 10 or 1.0)
        self.floor = params.failure_reward
        self.low, self.high = space.low.astype(float), space.high.astype(float)
        self.dims = int(space.shape[0])
        self.name = f"gymnasium:{params.env}"
        #: Seconds per step where the environment says (MuJoCo's do), else None: time in steps.
        self.dt = getattr(self.env.unwrapped, "dt", None)
        self.time = np.linspace(0.0, 1.0, self.steps)
        # Observations are kept as a trace where they are one flat array (a Box).
        self.box_observations = isinstance(self.env.observation_space, gymnasium.spaces.Box)

    def initial(self, n_knots: int) -> np.ndarray:
        """The middle of the action range at every knot, shape (dims, n_knots)."""
        return np.full((self.dims, n_knots), 0.5)

    def actions(self, policies: tuple[SplinePolicy, ...]) -> np.ndarray:
        """The open-loop action of every step, shape (steps, dims), in the action space's units."""
        u = np.stack([np.clip(p(self.time), 0.0, 1.0) for p in policies], axis=1)
        return self.low + u * (self.high - self.low)

    def evaluate(self, policies: tuple[SplinePolicy, ...], seed: int | None = None) -> Outcome:
        """One episode from ``env.reset(seed=seed)``: the mapped return, traces and metrics."""
        actions = self.actions(policies)
        dtype = self.env.action_space.dtype
        observation, _ = self.env.reset(seed=seed)
        observations, rewards = [observation], []
        terminated = truncated = False
        for action in actions:
            observation, r, terminated, truncated, _ = self.env.step(action.astype(dtype))
            observations.append(observation)
            rewards.append(float(r))
            if terminated or truncated:
                break
        n = len(rewards)
        episode_return = math.fsum(rewards)
        step = self.dt or 1.0
        traces = {"t": np.arange(n) * step, "action": actions[:n], "step_reward": np.array(rewards),
                  "return": np.cumsum(rewards)}
        if self.box_observations:
            traces["observation"] = np.array([np.ravel(o) for o in observations], dtype=float)
        metrics = {"return": episode_return, "steps": n, "terminated": bool(terminated), "truncated": bool(truncated),
                   "seed": seed, "time_unit": "s" if self.dt else "step"}
        return Outcome(reward=reward_of_return(episode_return, self.target, self.scale, self.floor),
                       metrics=metrics, traces=traces)


def build_gymnasium_task(params: GymnasiumTaskParams):
    """The :class:`~evopolctl.tasks.user.UserTask` of a gymnasium table: its environment made
    under the task's timeout, its source the environment's entry point."""
    from evopolctl.tasks.user import TaskExited, TaskSource, TaskTimedOut, UserTask, distribution_of, user_code

    try:
        with user_code("gymnasium.make", params.timeout):
            episodes = GymnasiumEpisodes(params)
    except (TaskTimedOut, TaskExited, SystemExit) as exc:  # what GymnasiumEpisodes' own checks let through
        raise GymEnvError(f"task.env {params.env!r}: cannot make it: {type(exc).__name__}: {exc}") from None
    entry = episodes.env.spec.entry_point if isinstance(episodes.env.spec.entry_point, str) else "gymnasium"
    return UserTask(episodes, TaskSource(episodes.name, params.env, *distribution_of(entry)), params)
