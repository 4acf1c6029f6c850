"""The channel's contract, on a counter environment (observation = its step index)."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmdc.delays import ConstantDelay, RandomDelay, TraceDelay
from tests.delays.counter_env import CounterEnv

LENGTH = 30


def run(channel: RandomDelay, seed: int, max_steps: int = 200) -> list[tuple]:
    """Send actions 100, 101, ... until the agent's episode ends; return what came back."""
    channel.reset(seed=seed)
    steps = []
    for t in range(max_steps):
        obs, reward, terminated, truncated, info = channel.step(np.array([100.0 + t]))
        steps.append((obs[0], reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return steps


@settings(max_examples=60, deadline=None)
@given(action_delay=st.integers(0, 8), observation_delay=st.integers(0, 8))
def test_constant_delays_shift_both_streams(action_delay: int, observation_delay: int) -> None:
    env = CounterEnv(LENGTH)
    channel = RandomDelay(env, action_delay, observation_delay, initial_action=np.array([-1.0]))
    steps = run(channel, seed=0)
    received = [obs for obs, *_ in steps]
    # Agent step t receives what environment step t - d produced: the counter t - d + 1.
    assert received == [float(max(t - observation_delay + 1, 0)) for t in range(len(steps))]
    # Environment step j applies the action sent at j - k, the initial action before that.
    expected = [-1.0 if j < action_delay else 100.0 + j - action_delay for j in range(LENGTH)]
    assert env.applied == expected
    # The agent's episode ends when the final observation arrives.
    assert len(steps) == LENGTH + observation_delay
    assert steps[-1][3] and not any(truncated for *_, truncated, _ in steps[:-1])
    assert steps[-1][4]["environment_steps"] == LENGTH


@settings(max_examples=60, deadline=None)
@given(
    action_range=st.tuples(st.integers(0, 6), st.integers(0, 6)).map(sorted),
    observation_range=st.tuples(st.integers(0, 6), st.integers(0, 6)).map(sorted),
    seed=st.integers(0, 2**16),
)
def test_random_delays_respect_their_ranges(
    action_range: list[int], observation_range: list[int], seed: int
) -> None:
    env = CounterEnv(LENGTH)
    channel = RandomDelay(env, tuple(action_range), tuple(observation_range))
    steps = run(channel, seed=seed)
    (a_min, a_max), (o_min, o_max) = action_range, observation_range
    received = [obs for obs, *_ in steps]
    assert received == sorted(received)  # never back in time
    for t, (obs, _, _, _, info) in enumerate(steps):
        age = info["observation_age"]
        assert age == t + 1 - obs  # the counter tells when it was produced
        assert age <= o_max
        assert obs == 0.0 or age >= o_min
    for j, applied in enumerate(env.applied):
        age = steps[j][4]["action_age"]
        if applied == 0.0:  # the initial action, "sent" just before the episode
            assert j < a_max and age == j + 1
            continue
        sent = applied - 100.0
        assert age == j - sent
        assert a_min <= age <= a_max  # no action before it could arrive, none held too long
    assert all(info["action_age"] == -1 for *_, info in steps[LENGTH:])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), loss=st.floats(0.0, 0.9))
def test_rewards_add_up_to_the_environments_even_with_loss(seed: int, loss: float) -> None:
    channel = RandomDelay(
        CounterEnv(LENGTH), (0, 3), (1, 5), action_loss=loss, observation_loss=loss
    )
    steps = run(channel, seed=seed)
    assert sum(reward for _, reward, *_ in steps) == sum(range(LENGTH))
    assert steps[-1][3]  # the final packet is never lost


def test_lost_packets_never_arrive() -> None:
    env = CounterEnv(LENGTH)
    steps = run(RandomDelay(env, 0, 0, action_loss=0.5, observation_loss=0.5), seed=3)
    received = [obs for obs, *_ in steps]
    assert env.applied != [100.0 + j for j in range(LENGTH)]  # some actions lost: older applied
    assert set(env.applied) <= {0.0} | {100.0 + j for j in range(LENGTH)}
    assert len(set(received)) < LENGTH  # some observations skipped
    assert received[-1] == LENGTH


def test_reset_clears_every_queue_and_the_same_seed_repeats() -> None:
    channel = RandomDelay(CounterEnv(LENGTH), (2, 6), (1, 5))
    first = run(channel, seed=11)
    channel.reset(seed=5)
    for t in range(7):  # leave packets in flight in both directions
        channel.step(np.array([500.0 + t]))
    again = run(channel, seed=11)
    assert [s[:4] for s in first] == [s[:4] for s in again]
    assert 500.0 not in channel.env.unwrapped.applied


def test_zero_delay_is_the_bare_environment() -> None:
    env, bare = CounterEnv(LENGTH), CounterEnv(LENGTH)
    channel = RandomDelay(env)
    channel.reset(seed=0)
    bare.reset(seed=0)
    for t in range(LENGTH):
        action = np.array([float(t)])
        got, expected = channel.step(action), bare.step(action)
        assert got[:4] == (expected[0], expected[1], expected[2], expected[3])
        assert got[4]["observation_age"] == 0 and got[4]["action_age"] == 0


def test_the_first_reset_uses_the_constructor_seed() -> None:
    first = run(RandomDelay(CounterEnv(LENGTH), (0, 4), (0, 4), seed=9), seed=9)
    channel = RandomDelay(CounterEnv(LENGTH), (0, 4), (0, 4), seed=9)
    channel.reset()
    second = [channel.step(np.array([100.0 + t])) for t in range(len(first))]
    assert [s[0] for s in first] == [s[0][0] for s in second]


def test_milliseconds_use_the_control_period() -> None:
    channel = RandomDelay(CounterEnv(), "80ms", ("40ms", "200ms"))
    assert repr(channel.action_delay) == "ConstantDelay(2)"
    assert repr(channel.observation_delay) == "UniformDelay(1, 5)"
    assert channel.max_total_delay == 7 and channel.stochastic_range == 4


@pytest.mark.parametrize(
    ("kwargs", "constant"),
    [
        ({"action_delay": 3}, 3),
        ({"action_delay": (2, 6)}, None),
        ({"action_delay": (2, 6), "playout": True}, 6),  # the buffer holds all to the largest
        ({"action_delay": 3, "action_loss": 0.1}, None),  # a lost action never arrives
        ({"action_delay": (2, 6), "playout": True, "action_loss": 0.1}, None),
    ],
)
def test_an_action_delay_is_constant_when_every_action_takes_as_long(kwargs, constant) -> None:  # type: ignore[no-untyped-def]
    assert RandomDelay(CounterEnv(), **kwargs).constant_action_delay == constant


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"action_delay": -1}, ValueError, "action_delay must be >= 0 steps, got -1"),
        (
            {"observation_delay": (5, 2)},
            ValueError,
            r"observation_delay range must have min <= max",
        ),
        ({"observation_delay": ()}, ValueError, r"range must be a \(min, max\) pair"),
        ({"action_delay": "50ms"}, ValueError, "whole number of 40 ms control periods"),
        ({"action_delay": "-40ms"}, ValueError, "steps or milliseconds like '80ms'"),
        ({"action_delay": 1.5}, TypeError, "action_delay must be an int"),
        ({"action_loss": 1.0}, ValueError, r"action_loss must be a probability in \[0, 1\)"),
        ({"observation_loss": -0.1}, ValueError, "observation_loss must be a probability"),
        ({"initial_action": np.array([1e9])}, ValueError, "initial_action must lie in"),
    ],
)
def test_bad_arguments_are_rejected(kwargs: dict, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        RandomDelay(CounterEnv(), **kwargs)


def test_bad_actions_are_rejected_when_sent() -> None:
    channel = RandomDelay(CounterEnv(), ConstantDelay(3))
    channel.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(1,\)"):
        channel.step(np.zeros(2))
    with pytest.raises(ValueError, match="action must be finite"):
        channel.step(np.array([np.nan]))
    with pytest.raises(RuntimeError, match="call reset"):
        RandomDelay(CounterEnv()).step(np.zeros(1))


def test_milliseconds_need_a_control_period() -> None:
    env = CounterEnv()
    del env.control_period_ms
    with pytest.raises(ValueError, match="needs the control period"):
        RandomDelay(env, "80ms")


def test_every_packet_arrives_once_in_the_arrivals() -> None:
    channel = RandomDelay(CounterEnv(LENGTH), 2, (0, 6))
    steps = run(channel, seed=4)
    times = sorted(time for *_, info in steps for time, _ in info["arrivals"])
    assert len(times) == len(set(times)) and set(times) <= set(range(1, LENGTH + 1))
    # Overtaken packets are included; only those still in flight when the final packet ends
    # the episode (within its last 6 steps) never arrive.
    assert set(range(1, LENGTH - 6)) <= set(times) and LENGTH in times
    for *_, info in steps:
        for time, observation in info["arrivals"]:
            assert observation[0] == time  # the counter's state at that time


class InPlaceCounter(CounterEnv):
    """Reuses one observation array, as some simulators do."""

    def reset(self, **kwargs):  # type: ignore[no-untyped-def]
        self.buffer = np.zeros(1)
        super().reset(**kwargs)
        return self.buffer, {"step": 0}

    def step(self, action):  # type: ignore[no-untyped-def]
        _, reward, terminated, truncated, info = super().step(action)
        self.buffer[0] = len(self.applied)
        return self.buffer, reward, terminated, truncated, info


def test_an_environment_reusing_its_arrays_does_not_leak_through_the_delay() -> None:
    steps = run(RandomDelay(InPlaceCounter(LENGTH), 0, 3), seed=0)
    assert [obs for obs, *_ in steps][:6] == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]


def test_one_trace_for_both_directions_keeps_a_position_per_direction() -> None:
    trace = TraceDelay([40.0, 80.0, 120.0, 160.0], control_period_ms=40)
    shared = RandomDelay(CounterEnv(), trace, trace, seed=3)
    assert shared.observation_delay is not shared.action_delay
    apart = RandomDelay(
        CounterEnv(),
        TraceDelay([40.0, 80.0, 120.0, 160.0], control_period_ms=40),
        TraceDelay([40.0, 80.0, 120.0, 160.0], control_period_ms=40),
        seed=3,
    )
    runs = []
    for channel in (shared, apart):
        channel.reset(seed=3)
        runs.append([channel.step(np.array([float(t)]))[4]["observation_age"] for t in range(20)])
    assert runs[0] == runs[1]  # each direction reads its own trace, as with two objects


def test_a_control_period_other_than_the_systems_is_refused() -> None:
    # "20ms" around a 40 ms system would silently become one 40 ms step.
    with pytest.raises(ValueError, match="control_period_ms must be the environment's own, 40 ms"):
        RandomDelay(CounterEnv(), "20ms", 1, control_period_ms=20)
    assert RandomDelay(CounterEnv(), "80ms", 1, control_period_ms=40).action_delay.max_steps == 2


def test_a_playout_buffer_applies_every_action_at_the_largest_delay() -> None:
    env = CounterEnv(LENGTH)
    channel = RandomDelay(env, (1, 4), 0, initial_action=np.array([-1.0]), playout=True)
    run(channel, seed=3)
    assert env.applied == [-1.0] * 4 + [100.0 + j - 4 for j in range(4, LENGTH)]
    with pytest.raises(ValueError, match="would hold every action past the episode's"):
        RandomDelay(gym.make("pmdc/LocalRemotePointMass-v0"), (1, 50), 0, playout=True)
