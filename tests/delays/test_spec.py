"""The delay specification: every form parses, prints back to itself, and errors name the form."""

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pmdc.delays import PRESETS, ConstantDelay, EmpiricalDelay, TraceDelay, UniformDelay
from pmdc.delays.spec import DelaySpec, parse_delay

steps = st.integers(0, 60)
milliseconds = st.integers(0, 60).map(lambda n: f"{40 * n}ms")
single = st.one_of(steps.map(str), milliseconds)
ranges = st.one_of(
    st.tuples(steps, steps).map(lambda p: f"{min(p)}-{max(p)}"),
    st.tuples(st.integers(0, 60), st.integers(0, 60)).map(
        lambda p: f"{40 * min(p)}ms-{40 * max(p)}ms"
    ),
)
direction = st.one_of(single, ranges, st.just("wifi"))
loss = st.one_of(st.just(0.0), st.floats(0.0, 0.99, allow_nan=False).map(lambda x: round(x, 3)))


@given(direction, direction, loss, loss)
def test_a_specification_prints_back_to_itself(
    action: str, observation: str, action_loss: float, observation_loss: float
) -> None:
    spec = DelaySpec(
        action=action,
        observation=observation,
        action_loss=action_loss,
        observation_loss=observation_loss,
    ).replaced()
    again = parse_delay(spec.text)
    assert again == spec
    assert again.distributions(40)[0].max_steps == spec.distributions(40)[0].max_steps


def test_the_forms_mean_what_they_say(tmp_path: Path) -> None:
    trace = tmp_path / "trace.csv"
    trace.write_text("40\n80\n")
    spec = parse_delay(f"action=320ms observation=trace:{trace}")
    action, observation = spec.distributions(40)
    assert repr(action) == "ConstantDelay(8)" and isinstance(observation, TraceDelay)
    action, observation = parse_delay("action=1-5 observation=40ms-200ms").distributions(20)
    assert (action.min_steps, action.max_steps) == (1, 5) and isinstance(action, UniformDelay)
    assert (observation.min_steps, observation.max_steps) == (2, 10)
    wifi, _ = parse_delay("action=wifi observation=0").distributions(40)
    assert isinstance(wifi, EmpiricalDelay) and (wifi.min_steps, wifi.max_steps) == (1, 3)
    assert isinstance(parse_delay("none").distributions(40)[0], ConstantDelay)


def test_presets_and_their_changes() -> None:
    for name, preset in PRESETS.items():
        assert parse_delay(name) is preset and preset.text == name
    changed = parse_delay("preset=paper-250-290 observation_loss=0.05")
    assert changed.text == "action=24 observation=1-5 observation_loss=0.05"
    assert changed.replaced(observation_loss=0.0) is PRESETS["paper-250-290"]
    assert parse_delay("action=16 observation=1-5") is PRESETS["paper-170-210"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "delay must be a preset"),
        ("paper-1-2", "'paper-1-2' is neither a preset"),
        ("action", "'action' is neither a preset"),
        ("speed=3", "'speed=3' is neither a preset"),
        ("action=1 action=2", "action is given twice"),
        ("preset=fast", "preset must be one of"),
        ("action=fast", "action delay must be steps (24), milliseconds (320ms)"),
        ("observation=1-", "observation delay must be steps"),
        ("observation=40ms-5", "observation delay must be steps"),
        ("action=trace:", "action delay must be steps"),
        ("observation_loss=1", "observation_loss must be a probability in [0, 1), got 1.0"),
        ("action_loss=many", "action_loss must be a probability in [0, 1), got 'many'"),
    ],
)
def test_every_malformed_form_is_one_line_naming_it(text: str, message: str) -> None:
    with pytest.raises(ValueError, match="delay") as caught:
        parse_delay(text)
    assert message in str(caught.value) and "\n" not in str(caught.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("action=5-1", "range must have its smaller end first"),
        ("action=30ms", "must be a whole number of 40 ms control periods"),
        ("action=20000", r"in [0, 10000]"),
        ("action=trace:/no/such.csv", "does not exist"),
    ],
)
def test_what_needs_the_period_is_refused_at_it(text: str, message: str) -> None:
    with pytest.raises((ValueError, FileNotFoundError)) as caught:
        parse_delay(text).distributions(40)
    assert message in str(caught.value)


def test_losses_and_trace_paths_read_back_exactly(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    spec = parse_delay("action=8 observation=1-5 observation_loss=0.1234567")
    assert parse_delay(spec.text).observation_loss == 0.1234567
    assert parse_delay("action=0 observation=0 action_loss=0.9999999").action_loss == 0.9999999
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.csv").write_text("40\n")
    relative = parse_delay("action=trace:t.csv observation=1")
    assert relative.action == f"trace:{tmp_path / 't.csv'}"  # the same file from anywhere
    with pytest.raises(ValueError, match="trace path must not contain spaces"):
        PRESETS["none"].replaced(action="trace:my file.csv")  # --action-delay's way in


def test_the_layout_is_a_setting_and_the_teleop_presets_set_it() -> None:
    spec = parse_delay("preset=teleop-90-130 action=16-20")
    assert spec.text == "teleop-170-210" and spec.layout == "teleop"
    lossy = parse_delay("action=8-12 observation=1-5 action_loss=0.1 layout=teleop")
    assert lossy.text == "action=8-12 observation=1-5 action_loss=0.1 layout=teleop"
    assert parse_delay(lossy.text) == lossy
    assert parse_delay("preset=teleop-90-130 layout=paper").text == "action=8-12 observation=1-5"
    assert "forward link (command) 8-12 steps" in spec.describe(40).replace("16-20", "8-12")
    with pytest.raises(ValueError, match=r"layout must be one of \['paper', 'teleop'\]"):
        parse_delay("action=8 layout=star")
