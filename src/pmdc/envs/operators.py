"""Operators: what drives the local arm.

The paper's operator was a pre-trained SAC policy that its code does not ship. Ours are shipped:

* :class:`ScriptedPushOperator`, a push expert for FetchPush;
* :class:`PathOperator`, the point-mass twin's smooth random path follower;
* :class:`TrajectoryOperator`, which replays a recorded action sequence from a file;
* :class:`HumanLikeOperator`, either of the first two with seeded human-like variation (speed,
  pauses, hesitation, small noise), the ``"human"`` operator;
* :class:`RandomReachOperator`, minimum-jerk moves to random targets at random times, the
  ``"reach"`` operator;
* any callable from the local observation (a FetchPush-style dict with ``observation``,
  ``achieved_goal`` and ``desired_goal``) to an action. An operator with a ``reset(observation,
  np_random)`` method has it called at the start of every episode.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pmdc.numbers_csv import read_number_rows

LocalObservation = Mapping[str, np.ndarray]
OperatorLike = Callable[[LocalObservation], np.ndarray]


@runtime_checkable
class ResettableOperator(Protocol):
    """An operator with per-episode state."""

    def reset(self, observation: LocalObservation, np_random: np.random.Generator) -> None:
        """Start a new episode from ``observation``."""

    def __call__(self, observation: LocalObservation) -> np.ndarray:
        """The local arm's action for ``observation``."""


class ScriptedPushOperator:
    """A scripted push expert for FetchPush (observation layout of gymnasium-robotics).

    Each step it looks at the block ``b``, the goal ``g`` and the gripper ``p`` in the table
    plane, with the push direction ``d = (g - b) / |g - b|``:

    1. *approach*: rise to a safe height above the table, then move to the pre-push point
       ``b - standoff * d`` behind the block;
    2. *descend* there to the block's height;
    3. *push* along ``d`` (speed falling with the remaining distance), steering the block back
       onto the line to the goal;
    4. *re-plan* (back to 1) when the block slips off the gripper's face, i.e. the gripper is no
       longer behind the block within ``lateral_tolerance``.

    Args:
        gain: proportional gain from position error (m) to action; use
            :meth:`for_control_period` for the gain that suits a control period.
        standoff: distance (m) behind the block's centre where the gripper starts a push.
        lift: height (m) above the block's centre for moving around the block.
        lateral_tolerance: sideways offset (m) from the push line beyond which it re-plans.
    """

    def __init__(
        self,
        *,
        gain: float = 10.0,
        standoff: float = 0.055,
        lift: float = 0.06,
        lateral_tolerance: float = 0.02,
    ) -> None:
        self.gain = gain
        self.standoff = standoff
        self.lift = lift
        self.lateral_tolerance = lateral_tolerance
        self._pushing = False

    @classmethod
    def for_control_period(cls, control_period_ms: float) -> ScriptedPushOperator:
        """The operator with its gain set for a control period: ``10 * sqrt(min(period, 40) / 40)``.

        A shorter period leaves the arm less time to follow each command, so the 40 ms gain
        overshoots. Measured over 50 seeds with 2 s episodes: 90% success at 10 ms with gain 5
        (16-22% with 10 or 20), 100% at 20 ms with gain 7 (78% with 10), 96% at 40 ms with 10
        (30% with 15), and at 80 ms 92% with 10 against 72% with 14, hence the cap.
        """
        return cls(gain=10.0 * float(np.sqrt(min(control_period_ms, 40.0) / 40.0)))

    @property
    def pushing(self) -> bool:
        """Whether it is in a push's phase 3 (it leaves it when the block slips off)."""
        return self._pushing

    def reset(self, observation: LocalObservation, np_random: np.random.Generator) -> None:
        """Forget the previous episode's phase."""
        del observation, np_random
        self._pushing = False

    def __call__(self, observation: LocalObservation) -> np.ndarray:
        """The gripper displacement command for this step (4-D, gripper channel 0)."""
        obs = observation["observation"]
        grip, block, goal = obs[0:3], obs[3:6], observation["desired_goal"]
        to_goal = goal[:2] - block[:2]
        distance = float(np.linalg.norm(to_goal))
        if distance < 0.01:
            return np.zeros(4)
        direction = to_goal / distance
        side = np.array([-direction[1], direction[0]])
        relative = grip[:2] - block[:2]
        along, lateral = float(relative @ direction), float(relative @ side)
        height = grip[2] - block[2]

        behind = along < -0.6 * self.standoff and abs(lateral) < self.lateral_tolerance
        if self._pushing and not behind:
            self._pushing = False  # the block slipped off the gripper's face: re-plan
        if self._pushing:
            # Push through the block towards the goal, correcting the sideways offset.
            target_xy = block[:2] + direction * min(distance, 0.05) - side * lateral
            target_z = block[2]
        else:
            pre_push = block[:2] - self.standoff * direction
            over_pre_push = float(np.linalg.norm(grip[:2] - pre_push)) < 0.01
            if over_pre_push:
                target_xy, target_z = pre_push, block[2]
                self._pushing = abs(height) < 0.01
            elif height < self.lift - 0.02 and np.linalg.norm(relative) < 0.09:
                target_xy, target_z = grip[:2], block[2] + self.lift  # rise clear of the block
            else:
                target_xy, target_z = pre_push, block[2] + self.lift
        target = np.array([target_xy[0], target_xy[1], target_z])
        return np.append(np.clip(self.gain * (target - grip), -1.0, 1.0), 0.0)


class PathOperator:
    """The point-mass twin's operator: follows a smooth random path to a random goal.

    At reset it draws a path from the start position to the observation's ``desired_goal``: a
    smoothstep blend plus a sinusoidal wiggle that vanishes at both ends, over ``episode_steps``.
    Each step it commands ``gain * (path[t + 1] - x)``, clipped to ``[-1, 1]``.

    Args:
        episode_steps: length of the path in steps (the episode length).
        wiggle: amplitude (m) of the sideways wiggle.
        gain: proportional gain from position error (m) to action.
    """

    def __init__(self, *, episode_steps: int = 50, wiggle: float = 0.05, gain: float = 20.0):
        self.episode_steps = episode_steps
        self.wiggle = wiggle
        self.gain = gain
        self._path = np.zeros((episode_steps + 1, 3))
        self._step = 0

    def reset(self, observation: LocalObservation, np_random: np.random.Generator) -> None:
        """Draw this episode's path."""
        start = observation["achieved_goal"]
        goal = observation["desired_goal"]
        s = np.linspace(0.0, 1.0, self.episode_steps + 1)[:, None]
        # Reach the goal at 80% of the episode and hold it there.
        blend = np.clip(s / 0.8, 0.0, 1.0)
        smooth = blend * blend * (3.0 - 2.0 * blend)
        cycles = np_random.uniform(0.5, 1.5, size=3)
        phase = np_random.uniform(0.0, 2.0 * np.pi, size=3)
        amplitude = self.wiggle * np_random.uniform(-1.0, 1.0, size=3)
        envelope = np.sin(np.pi * blend)
        wiggle = amplitude * envelope * np.sin(2.0 * np.pi * cycles * blend + phase)
        self._path = start + (goal - start) * smooth + wiggle
        self._step = 0

    def __call__(self, observation: LocalObservation) -> np.ndarray:
        """The displacement command towards the next point of the path."""
        position = observation["achieved_goal"]
        target = self._path[min(self._step + 1, self.episode_steps)]
        self._step += 1
        return np.clip(self.gain * (target - position), -1.0, 1.0)


#: The length of :meth:`HumanLikeOperator.hidden_state`.
HIDDEN_STATE_SIZE = 4


class HumanLikeOperator:
    """An operator with human-like variation around a deterministic one, seeded per episode.

    At reset it draws the episode's speed, a factor in ``[min_speed, 1]`` on every command; each
    step it may start a pause (the hand rests: zero command) or a hesitation (the hand slows to
    ``hesitation_speed`` of its command), and it adds Gaussian noise of ``noise`` (in action
    units) to what it commands. The operator it varies is called every step, paused or not, so
    its own state (a path's clock, a push's phase) goes on. Its draws come from the episode's
    ``np_random``, so one seed gives one episode.

    Push success over 50 FetchPush episodes of 50 steps at 40 ms (``benchmarks/operators.py``)
    is in the README's operator table.

    Args:
        operator: the deterministic operator it varies.
        action_size: length of the operator's action; the last ``action_size - 3`` entries (a
            gripper channel) pass through unchanged.
        min_speed: the slowest episode's speed factor.
        pause_chance: chance per step of starting a pause.
        pause_steps: the inclusive range of a pause's length in steps.
        hesitation_chance: chance per step of starting a hesitation.
        hesitation_steps: the inclusive range of a hesitation's length in steps.
        hesitation_speed: the speed factor while hesitating.
        noise: standard deviation of the noise on each movement command.
    """

    def __init__(
        self,
        operator: OperatorLike,
        *,
        action_size: int,
        min_speed: float = 0.6,
        pause_chance: float = 0.03,
        pause_steps: tuple[int, int] = (3, 8),
        hesitation_chance: float = 0.05,
        hesitation_steps: tuple[int, int] = (2, 5),
        hesitation_speed: float = 0.3,
        noise: float = 0.05,
    ) -> None:
        self.operator = operator
        self.action_size = action_size
        self.min_speed = min_speed
        self.pause_chance = pause_chance
        self.pause_steps = pause_steps
        self.hesitation_chance = hesitation_chance
        self.hesitation_steps = hesitation_steps
        self.hesitation_speed = hesitation_speed
        self.noise = noise
        self._rng = np.random.default_rng(0)
        self._speed = 1.0
        self._paused = 0
        self._hesitating = 0

    def reset(self, observation: LocalObservation, np_random: np.random.Generator) -> None:
        """Reset the operator it varies and draw this episode's speed and stream of events."""
        if isinstance(self.operator, ResettableOperator):
            self.operator.reset(observation, np_random)
        self._rng = np.random.default_rng(np_random.integers(2**63))
        self._speed = float(self._rng.uniform(self.min_speed, 1.0))
        self._paused = self._hesitating = 0

    def hidden_state(self) -> np.ndarray:
        """What it holds that its hand's path shows only in part, if at all.

        The episode's speed factor, the steps left of the pause it is in and of its hesitation
        (0 when none), and 1 while the operator it varies is pushing (a
        :class:`ScriptedPushOperator` in phase 3; else 0): what :func:`fork_operator`'s copies
        know and the local site does not (``benchmarks/teleop_forecast_state.py`` measures
        what it is worth to a forecast); :data:`HIDDEN_STATE_SIZE` floats. Read after a
        command, the steps left are those of the commands to come.
        """
        pushing = isinstance(self.operator, ScriptedPushOperator) and self.operator.pushing
        return np.array([self._speed, self._paused, self._hesitating, pushing], dtype=np.float64)

    def __call__(self, observation: LocalObservation) -> np.ndarray:
        """The varied command for this step."""
        action = np.array(self.operator(observation), dtype=np.float64)
        if self._paused == 0 and self._rng.random() < self.pause_chance:
            self._paused = int(self._rng.integers(self.pause_steps[0], self.pause_steps[1] + 1))
        if self._hesitating == 0 and self._rng.random() < self.hesitation_chance:
            low, high = self.hesitation_steps
            self._hesitating = int(self._rng.integers(low, high + 1))
        scale = self._speed
        if self._paused:
            self._paused -= 1
            scale = 0.0
        elif self._hesitating:
            self._hesitating -= 1
            scale *= self.hesitation_speed
        movement = scale * action[:3]
        if scale:
            movement = movement + self._rng.normal(0.0, self.noise, size=3)
        action[:3] = np.clip(movement, -1.0, 1.0)
        return action


def minimum_jerk(start: np.ndarray, end: np.ndarray, steps: int) -> np.ndarray:
    """The minimum-jerk path from ``start`` to ``end`` in ``steps`` steps, both ends included.

    ``x(s) = start + (end - start) (10 s^3 - 15 s^4 + 6 s^5)`` for ``s`` from 0 to 1: zero
    velocity and acceleration at both ends (Flash and Hogan, 1985).
    """
    s = np.linspace(0.0, 1.0, steps + 1)[:, None]
    return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)


class RandomReachOperator:
    """Minimum-jerk moves to random targets at random times: an operator with no pattern.

    At reset it draws a sequence of reaches: a rest of ``rest_s`` seconds, then a move of
    ``move_s`` seconds along :func:`minimum_jerk` to a target drawn uniformly in the box
    ``start + [-reach, reach] x [-reach, reach] x [0, lift]``, and so on for the episode. Each
    step it commands ``gain * (path[t + 1] - x)``, clipped to ``[-1, 1]``, as
    :class:`PathOperator` does. It does not aim at the block: its push success is what chance
    gives (the README's operator table).

    Args:
        action_size: length of the action (3 for the point mass, 4 for FetchPush's gripper).
        control_period_ms: the system's control period, to turn seconds into steps.
        episode_steps: length of the path in steps.
        reach: half-width (m) of the targets' box in the table plane.
        lift: height (m) of the targets' box above the start.
        move_s: the inclusive range of a move's duration (s).
        rest_s: the inclusive range of a rest's duration (s).
        gain: proportional gain from position error (m) to action.
    """

    def __init__(
        self,
        *,
        action_size: int,
        control_period_ms: float,
        episode_steps: int = 50,
        reach: float = 0.15,
        lift: float = 0.1,
        move_s: tuple[float, float] = (0.4, 1.2),
        rest_s: tuple[float, float] = (0.0, 0.4),
        gain: float = 10.0,
    ) -> None:
        self.action_size = action_size
        self.control_period_ms = control_period_ms
        self.episode_steps = episode_steps
        self.reach = reach
        self.lift = lift
        self.move_s = move_s
        self.rest_s = rest_s
        self.gain = gain
        self._path = np.zeros((episode_steps + 1, 3))
        self._step = 0

    def reset(self, observation: LocalObservation, np_random: np.random.Generator) -> None:
        """Draw this episode's reaches."""
        start = np.asarray(observation["observation"][:3], dtype=np.float64)
        period_s = self.control_period_ms / 1000.0
        points, here = [start], start
        while len(points) <= self.episode_steps:
            rest = round(np_random.uniform(*self.rest_s) / period_s)
            points += [here] * rest
            target = start + np_random.uniform(
                [-self.reach, -self.reach, 0.0], [self.reach, self.reach, self.lift]
            )
            move = max(1, round(np_random.uniform(*self.move_s) / period_s))
            points += list(minimum_jerk(here, target, move)[1:])
            here = target
        self._path = np.array(points[: self.episode_steps + 1])
        self._step = 0

    def __call__(self, observation: LocalObservation) -> np.ndarray:
        """The displacement command towards the next point of the path."""
        position = np.asarray(observation["observation"][:3], dtype=np.float64)
        target = self._path[min(self._step + 1, self.episode_steps)]
        self._step += 1
        action = np.zeros(self.action_size)
        action[:3] = np.clip(self.gain * (target - position), -1.0, 1.0)
        return action


class TrajectoryOperator:
    """Replays a recorded sequence of local actions, one per step, then holds still.

    Args:
        actions: array of shape ``(steps, action_dim)``.
    """

    def __init__(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.ndim != 2 or actions.shape[0] == 0:
            raise ValueError(
                f"actions must have shape (steps, action_dim) with steps > 0, got {actions.shape}"
            )
        if not np.all(np.isfinite(actions)):
            raise ValueError("actions must be finite, got NaN or infinite values")
        self.actions = actions
        self._step = 0

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> TrajectoryOperator:
        """Load a trajectory from ``.npy`` or ``.csv`` (one action per row).

        In a CSV file a first line of text alone is a header (:mod:`pmdc.numbers_csv`'s rule).
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"operator trajectory file {str(path)!r} does not exist")
        if path.suffix == ".npy":
            actions = np.load(path)
        elif path.suffix == ".csv":
            rows = read_number_rows(path, "operator trajectory file")
            if not rows:
                raise ValueError(f"operator trajectory file {str(path)!r} holds no action")
            if len({len(row) for row in rows}) > 1:
                raise ValueError(
                    f"operator trajectory file {str(path)!r}: every row must hold one action "
                    f"of the same size, got rows of {sorted({len(row) for row in rows})} values"
                )
            actions = np.array(rows, dtype=np.float64).reshape(len(rows), -1)
        else:
            raise ValueError(
                f"operator trajectory file must end in .npy or .csv, got {str(path)!r}"
            )
        return cls(actions)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the trajectory as ``.npy`` or ``.csv``, readable by :meth:`from_file`."""
        path = Path(path)
        if path.suffix == ".npy":
            np.save(path, self.actions)
        elif path.suffix == ".csv":
            np.savetxt(path, self.actions, delimiter=",")
        else:
            raise ValueError(
                f"operator trajectory file must end in .npy or .csv, got {str(path)!r}"
            )

    def reset(self, observation: LocalObservation, np_random: np.random.Generator) -> None:
        """Replay from the first action."""
        del observation, np_random
        self._step = 0

    def __call__(self, observation: LocalObservation) -> np.ndarray:
        """The next recorded action, or zeros once the recording has run out."""
        del observation
        if self._step >= len(self.actions):
            return np.zeros(self.actions.shape[1])
        action = self.actions[self._step]
        self._step += 1
        return action


def fork_operator(operator: OperatorLike, rng: np.random.Generator) -> OperatorLike:
    """A copy of ``operator`` in its present state whose random draws from now on come from ``rng``.

    A sample of what the operator may do next: the copy knows what the operator holds now (a
    push's phase; a :class:`HumanLikeOperator`'s episode speed and the pause or hesitation it is
    in) but draws its coming pauses, hesitations and noise afresh. An operator that drew its
    whole episode at reset (:class:`PathOperator`, :class:`RandomReachOperator`, a trajectory)
    is copied with that plan, so its copy knows the rest of the episode. The original is left
    untouched.
    """
    forked = copy.deepcopy(operator)
    if isinstance(forked, HumanLikeOperator):
        forked._rng = rng
    return forked


#: The operators an environment builds by name; a trajectory file or a callable also works.
OPERATORS = ("scripted", "human", "reach")


def resolve_operator(
    operator: Any,
    default: Callable[[], OperatorLike],
    *,
    action_size: int,
    control_period_ms: float,
    episode_steps: int,
) -> OperatorLike:
    """Turn the ``operator`` argument of an environment into an operator.

    Args:
        operator: ``None`` or ``"scripted"`` for the environment's default (its deterministic
            expert), ``"human"`` for that expert with :class:`HumanLikeOperator`'s variation,
            ``"reach"`` for a :class:`RandomReachOperator`, a path to a ``.npy``/``.csv``
            trajectory, or a callable.
        default: builds the environment's default operator.
        action_size: the local arm's action length.
        control_period_ms: the system's control period.
        episode_steps: the operator's episode length.

    Raises:
        ValueError: for a string that is neither an operator's name nor an existing trajectory
            file.
        TypeError: for anything else that is not callable.
    """
    if operator is None or operator == "scripted":
        return default()
    if operator == "human":
        return HumanLikeOperator(default(), action_size=action_size)
    if operator == "reach":
        return RandomReachOperator(
            action_size=action_size,
            control_period_ms=control_period_ms,
            episode_steps=episode_steps,
        )
    if isinstance(operator, (str, os.PathLike)):
        path = Path(operator)
        if path.suffix in (".npy", ".csv") and path.is_file():
            return TrajectoryOperator.from_file(path)
        raise ValueError(
            f"operator must be one of {list(OPERATORS)}, a path to an existing .npy/.csv "
            f"trajectory or a callable, got {str(operator)!r}"
        )
    if not callable(operator):
        raise TypeError(
            f"operator must be one of {list(OPERATORS)}, a trajectory path or a callable, "
            f"got {type(operator).__name__}"
        )
    return operator
