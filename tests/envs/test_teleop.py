"""The teleoperation layout: command packets over the forward link, the local site, controllers."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pmdc
from pmdc.delays import DelayDistribution, RandomDelay
from pmdc.envs.teleop import SENT, SETPOINT, LocalSite

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


class ScriptedDelay(DelayDistribution):
    """The delays of packets 0, 1, 2, ... in order, the same every episode."""

    def __init__(self, delays: list[int]) -> None:
        self.delays = delays
        self.min_steps, self.max_steps = min(delays), max(delays)
        self._next = 0

    def start_episode(self, rng: np.random.Generator) -> None:
        self._next = 0

    def sample(self, rng: np.random.Generator) -> int:
        delay = self.delays[self._next % len(self.delays)]
        self._next += 1
        return delay


def teleop_env(
    action_delay: Any, observation_delay: Any = 1, *, loss: float = 0.0, **system: Any
) -> LocalSite:
    env = gym.make(POINT_MASS, layout="teleop", **system)
    return LocalSite(
        RandomDelay(
            env,
            action_delay,
            observation_delay,
            action_loss=loss,
            playout=env.unwrapped.controller.buffers,
            seed=0,
        )
    )


def run_episode(env: gym.Env[Any, Any], action: np.ndarray, seed: int = 0) -> list[dict[str, Any]]:
    """Every agent step's info, with a constant action."""
    env.reset(seed=seed)
    infos, done = [], False
    while not done:
        *_, terminated, truncated, info = env.step(action)
        infos.append(info)
        done = terminated or truncated
    return infos


def constant_velocity(observation: dict[str, np.ndarray]) -> np.ndarray:
    """An operator pushing the mass along x: it soon moves the same distance every step."""
    return np.array([0.3, -0.1, 0.0])


GAINS = np.zeros(2, dtype=np.float32)


def test_every_packet_is_applied_from_its_arrival_and_the_newest_arrived_wins() -> None:
    delays = [5, 1, 4, 4, 2, 6, 1, 3]
    env = teleop_env(ScriptedDelay(delays), settle_steps=0, episode_steps=40)
    infos = run_episode(env, GAINS)
    arrivals = [s + delays[s % len(delays)] for s in range(len(infos))]
    sent_packets = {int(info["command"][SENT]): info["command"] for info in infos}
    for j, info in enumerate(infos[:40]):
        arrived = [s for s in range(j + 1) if arrivals[s] <= j]
        expected = max(arrived, default=-1)  # the newest sent among the arrived
        applied = info["applied_action"]
        assert applied[SENT] == expected
        assert info["action_age"] == (j - expected if expected >= 0 else j + 1)
        setpoint = info["environment_info"]["setpoint"]
        if expected < 0:
            assert np.array_equal(setpoint, infos[0]["environment_info"]["setpoint"])
        else:  # the packet as it was sent, bit for bit
            assert np.array_equal(applied, sent_packets[expected])
            assert np.array_equal(setpoint, sent_packets[expected][SETPOINT])


def test_a_packet_carries_the_operator_position_and_the_step_it_was_sent_at() -> None:
    env = teleop_env(3, settle_steps=0)
    env.reset(seed=1)
    for t in range(20):
        position = env.unwrapped.local_state()[0]
        *_, info = env.step(GAINS)
        assert info["command"][SENT] == t
        assert np.array_equal(info["command"][SETPOINT], position)


def test_lost_packets_are_never_applied() -> None:
    # With a constant delay d, packet s is the newest arrived at step s + d unless it was lost,
    # so a packet not applied then is lost: it must never be applied later either.
    delay = 3
    env = teleop_env(delay, loss=0.4, settle_steps=0)
    infos = run_episode(env, GAINS)
    applied = [int(info["applied_action"][SENT]) for info in infos[:50]]
    lost = [s for s in range(50 - delay) if applied[s + delay] != s]
    assert 5 < len(lost) < 40
    assert not set(lost) & set(applied)
    assert applied == sorted(applied)  # what the remote holds never goes back in time


def test_the_paper_layout_is_the_teleop_layout_with_an_instant_setpoint_link() -> None:
    # Constant gains behind a forward delay of d steps, held: the paths of the paper's layout
    # whose operator link delays the setpoint by d steps.
    delay = 4
    teleop_infos = run_episode(teleop_env(delay, settle_steps=0), GAINS, seed=3)
    paper = RandomDelay(gym.make(POINT_MASS, operator_link_delay=delay), delay, 1, seed=0)
    paper_infos = run_episode(paper, GAINS, seed=3)
    for key in ("remote_position", "local_position", "setpoint"):
        teleop_path = [info["environment_info"][key] for info in teleop_infos[:50]]
        paper_path = [info["environment_info"][key] for info in paper_infos[:50]]
        assert np.array_equal(teleop_path, paper_path), key


@pytest.mark.parametrize("buffered", [False, True])
def test_hold_lags_by_the_packet_age_and_extrapolation_is_exact_at_constant_velocity(
    buffered: bool,
) -> None:
    prefix = "buffer" if buffered else ""
    for controller in ("hold", "extrapolation"):
        name = f"{prefix}+{controller}".strip("+").replace("buffer+hold", "buffer")
        env = teleop_env((2, 6), operator=constant_velocity, controller=name, settle_steps=0)
        infos = run_episode(env, GAINS)
        # Where the operator is as the PD acts in step j: where step j - 1 left it.
        starts = [info["environment_info"]["local_position"] for info in infos[:50]]
        for j in range(30, 50):  # the operator moves at its constant velocity by now
            setpoint = infos[j]["environment_info"]["setpoint"]
            age = infos[j]["action_age"]
            assert age == 6 if buffered else 2 <= age <= 6
            if controller == "extrapolation":
                assert np.allclose(setpoint, starts[j - 1], rtol=0, atol=1e-9)
            else:
                step = np.linalg.norm(starts[j - 1] - starts[j - 2])
                assert np.isclose(np.linalg.norm(starts[j - 1] - setpoint), age * step)


def test_the_buffer_turns_every_delay_in_range_into_its_maximum() -> None:
    env = teleop_env((2, 6), controller="buffer", settle_steps=0)
    infos = run_episode(env, GAINS)
    ages = [info["action_age"] for info in infos[6:50]]
    assert ages == [6] * len(ages)
    assert [info["applied_action"][SENT] for info in infos[:6]] == [-1] * 6


def test_the_agent_sees_the_local_arm_now_and_the_remote_through_the_feedback_link() -> None:
    env = teleop_env(2, 3, observation="scene", settle_steps=0)
    env.reset(seed=0)
    remote_path = []
    for t in range(30):
        observation, *_, info = env.step(GAINS)
        step = info["environment_info"]
        remote_path.append(step["remote_position"])
        assert np.array_equal(observation[6:9], step["local_position"])  # no delay
        assert np.array_equal(observation[12:15], env.unwrapped._goal)  # the scene: its goal
        if t >= 3:  # the feedback link's 3 steps
            assert np.array_equal(observation[0:3], remote_path[t - 3])
            assert info["observation_age"] == 3


def test_the_setpoint_offset_is_bounded_and_added_at_send_time() -> None:
    env = teleop_env(1, command="gains+setpoint", offset_bound=0.1, settle_steps=0)
    env.reset(seed=0)
    position = env.unwrapped.local_state()[0]
    *_, info = env.step(np.array([0.0, 0.0, 1.0, -0.5, 3.0]))  # 3.0 is clipped to 1
    assert np.allclose(info["command"][SETPOINT], position + np.array([0.1, -0.05, 0.1]))


def test_after_the_operators_episode_it_holds_still_while_the_remote_settles() -> None:
    env = teleop_env((2, 6), episode_steps=20, settle_steps=15)
    infos = run_episode(env, GAINS)
    steps = [info["environment_info"] for info in infos if "environment_info" in info]
    assert len(steps) == 35
    assert [step["settling"] for step in steps] == [False] * 20 + [True] * 15
    held = [step["local_position"] for step in steps[20:]]
    assert np.allclose(held, held[0])
    assert steps[-1]["setpoint_error"] < steps[20]["setpoint_error"]


@pytest.mark.parametrize("env_id", pmdc.ENV_IDS)
def test_check_env_passes_in_the_teleop_layout(env_id: str) -> None:
    check_env(gym.make(env_id, layout="teleop", observation="scene").unwrapped)
    env = pmdc.make_env(env_id, delay="teleop-90-130", method="asac", seed=0)
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"layout": "teleop", "offset_bound": 0.0},
            r"offset_bound must be a number of metres in \(0, 1\], got 0.0",
        ),
        ({"layout": "teleop", "offset_bound": -1}, r"offset_bound must be a number"),
        (
            {"layout": "teleop", "controller": "smith"},
            r"controller must be one of \['hold', 'extrapolation', 'buffer', "
            r"'buffer\+extrapolation'\], got 'smith'",
        ),
        (
            {"layout": "teleop", "command": "torque"},
            r"command must be one of \['gains', 'gains\+setpoint'\]",
        ),
        (
            {"layout": "teleop", "observation": "pixels"},
            r"observation must be one of \['paper', 'scene'\]",
        ),
        ({"layout": "ring"}, r"layout must be one of \['paper', 'teleop'\]"),
        ({"controller": "buffer"}, r"controller 'buffer' needs layout='teleop'"),
        ({"command": "gains+setpoint"}, r"command 'gains\+setpoint' needs layout='teleop'"),
        (
            {"layout": "teleop", "operator_link_delay": 2},
            r"operator_link_delay must be 0 in the teleop layout",
        ),
        ({"layout": "teleop", "settle_steps": -1}, r"settle_steps must be an integer >= 0"),
        ({"operator": "puppet"}, r"operator must be one of \['scripted', 'human', 'reach'\]"),
    ],
)
def test_bad_layout_arguments_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gym.make(POINT_MASS, **kwargs)


def test_a_link_delay_the_buffer_cannot_hold_is_refused() -> None:
    with pytest.raises(
        ValueError,
        match="playout: a buffer releasing actions at the action delay's largest value, 60 "
        "steps, would hold every action past the episode's 50 steps",
    ):
        pmdc.make_env(POINT_MASS, delay="action=8-60 layout=teleop", controller="buffer")


def test_make_env_refuses_what_the_teleop_layout_does_not_take() -> None:
    with pytest.raises(ValueError, match="a playout buffer makes the forward link's delay"):
        pmdc.make_env(POINT_MASS, delay="teleop-90-130", method="pmdc")
    with pytest.raises(ValueError, match="layout 'paper' differs from the delay's"):
        pmdc.make_env(POINT_MASS, delay="teleop-90-130", layout="paper")
    with pytest.raises(ValueError, match="LocalSite needs a system built with layout='teleop'"):
        LocalSite(gym.make(POINT_MASS))


@pytest.mark.parametrize("command", ["gains", "gains+setpoint"])
def test_the_packet_history_holds_each_packet_in_flight_as_the_remote_will_apply_it(
    command: str,
) -> None:
    # An actions-only history leaves out where the hand was as each packet left; this one
    # gives every packet's setpoint, relative to the hand now, in units of the offset bound.
    env = pmdc.make_env(
        POINT_MASS, delay="teleop-90-130", method="asac", action_history="packets", seed=0,
        command=command, offset_bound=0.2,
    )  # fmt: skip
    site = pmdc.envs.teleop.local_site_of(env)
    assert site is not None
    length = env.env.length  # under the delay ages
    observation, _ = env.reset(seed=0)
    size = observation.size - 5 * length - 2
    history = observation[size : size + 5 * length].reshape(length, 5)
    assert np.array_equal(history, np.zeros((length, 5)))  # the no-packet, from the start
    sent, rng = [], np.random.default_rng(0)
    for _ in range(length + 5):
        observation, *_, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        sent.append(info["command"])
    history = observation[size : size + 5 * length].reshape(length, 5)
    now = np.array(site.position)
    for entry, packet in zip(history, sent[-length:], strict=True):
        assert np.allclose(entry[:2], packet[:2])
        assert np.allclose(now + 0.2 * entry[2:], packet[SETPOINT])
    assert np.abs(history[:, 2:]).max() > 0  # the hand moved while they were in flight


def test_an_action_history_a_view_does_not_have_is_refused() -> None:
    with pytest.raises(ValueError, match=r"action_history must be one of \['actions', 'packets'\]"):
        pmdc.make_env(POINT_MASS, delay="teleop-90-130", method="asac", action_history="sent")
    for method, delay in (("sac", "teleop-90-130"), ("asac", "paper-90-130")):
        with pytest.raises(ValueError, match="action_history 'packets' is for methods"):
            pmdc.make_env(POINT_MASS, delay=delay, method=method, action_history="packets")
