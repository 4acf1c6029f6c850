"""Seeds trained together learn exactly what they learn alone (the same arithmetic)."""

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from pmdc.experiments.lockstep import SeedFailures
from pmdc.experiments.rundir import CHECKPOINT
from pmdc.experiments.train import RunConfig, train, train_seeds
from pmdc.learning.dynamics import EnsembleDivergence, EnsembleDynamics
from tests.experiments.test_train import quick as quick_run
from tests.experiments.test_train import rows


def quick(**overrides: object) -> RunConfig:
    # 1,200 steps: past SAC's learning_starts (500) and the ensemble's (1,000 transitions).
    return quick_run(**{"steps": 1200, "checkpoint_every": 600, **overrides})


def evaluation(path: Path) -> dict[str, object]:
    summary = json.loads((path / "summary.json").read_text())
    # The process's, not the run's.
    process = ("wall_time", "core_time", "seeds_together", "peak_memory_mib")
    return {key: value for key, value in summary.items() if key not in process}


@pytest.mark.parametrize("method", ["sac", "pmdc"])  # the other methods differ in their views
def test_seeds_trained_together_match_each_seed_trained_alone(tmp_path: Path, method: str) -> None:
    seeds = [0, 1]
    together = [tmp_path / "together" / f"seed-{seed}" for seed in seeds]
    train_seeds([quick(method=method, seed=seed) for seed in seeds], together, progress=False)
    for seed, batched in zip(seeds, together, strict=True):
        alone = tmp_path / "alone" / f"seed-{seed}"
        train(quick(method=method, seed=seed), alone, progress=False)
        assert rows(batched) == rows(alone)
        assert evaluation(batched) == evaluation(alone)
    assert rows(together[0]) != rows(together[1])  # the seeds are different runs


def test_seeds_at_different_steps_resume_together_exactly(tmp_path: Path) -> None:
    # Seed 0 checkpointed at 600 steps, seed 1 new: in one batch they learn at different steps.
    straight = tmp_path / "straight"
    train(quick(method="pmdc"), straight, progress=False)
    ahead = tmp_path / "ahead"
    train(quick(method="pmdc", steps=600), ahead, progress=False)
    fresh = tmp_path / "fresh"
    train_seeds(
        [quick(method="pmdc"), quick(method="pmdc", seed=1)],
        [ahead, fresh],
        resume=True,
        progress=False,
    )
    assert rows(ahead) == rows(straight)
    alone = tmp_path / "alone"
    train(quick(method="pmdc", seed=1), alone, progress=False)
    assert rows(fresh) == rows(alone)


def test_a_failing_seed_stops_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    predict = EnsembleDynamics.predict_members

    def diverging(self: EnsembleDynamics, *args: object) -> object:
        if self.gradient_steps > 20 and self._generator.initial_seed() == 1:
            raise EnsembleDivergence("the ensemble diverged")
        return predict(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(EnsembleDynamics, "predict_members", diverging)
    outs = [tmp_path / "seed-0", tmp_path / "seed-1"]
    with pytest.raises(SeedFailures, match=r"seed 1: the ensemble diverged \(episode \d+"):
        train_seeds([quick(method="pmdc", seed=s) for s in (0, 1)], outs, progress=False)
    assert (outs[0] / "summary.json").is_file()
    assert not (outs[1] / "summary.json").exists()


def test_seeds_of_different_cells_are_refused_before_any_work(tmp_path: Path) -> None:
    sac, asac = quick(method="sac"), quick(method="asac", seed=1)
    with pytest.raises(ValueError, match="seed 1 differs from seed 0 in method"):
        train_seeds([sac, asac], [tmp_path / "a", tmp_path / "b"], progress=False)
    with pytest.raises(ValueError, match="each seed must appear once, got 0 twice"):
        train_seeds([sac, sac], [tmp_path / "a", tmp_path / "b"], progress=False)
    other = dataclasses.replace(sac, seed=1)
    with pytest.raises(ValueError, match="each out must appear once"):
        train_seeds([sac, other], [tmp_path / "a", tmp_path / "a"], progress=False)
    assert not any(tmp_path.iterdir())


def test_each_seed_counts_its_share_of_the_process_time(tmp_path: Path) -> None:
    # Seed 0 resumes at 600 steps, seed 1 starts: once seed 0 has finished, seed 1 trains alone.
    ahead, fresh = tmp_path / "ahead", tmp_path / "fresh"
    train(quick(steps=600), ahead, progress=False)
    before = json.loads((ahead / "summary.json").read_text())["core_time"]
    train_seeds([quick(), quick(seed=1)], [ahead, fresh], resume=True, progress=False)
    first, second = (json.loads((out / "summary.json").read_text()) for out in (ahead, fresh))
    assert first["seeds_together"] == second["seeds_together"] == 2
    for summary in (first, second):
        assert 0 < summary["core_time"] <= summary["wall_time"]
    # The second process's time is split between the two, not counted for each.
    assert (first["core_time"] - before) + second["core_time"] <= second["wall_time"]
    assert second["core_time"] > second["wall_time"] / 2  # its steps alone count whole


def test_a_resumed_seed_keeps_its_share(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train(quick(steps=600), out, progress=False)
    first = json.loads((out / "summary.json").read_text())["core_time"]
    train(quick(), out, resume=True, progress=False)
    summary = json.loads((out / "summary.json").read_text())
    assert first < summary["core_time"] <= summary["wall_time"]


def test_a_checkpoint_without_a_share_counts_as_trained_in_the_pack_it_resumes_into(
    tmp_path: Path,
) -> None:
    ahead, fresh = tmp_path / "ahead", tmp_path / "fresh"
    for out in (ahead, fresh):
        train(quick(steps=600, seed=int(out == fresh)), out, progress=False)
        state = torch.load(out / CHECKPOINT, weights_only=False)
        del state["core"]  # as the grid's checkpoints before 2026-12-20
        torch.save(state, out / CHECKPOINT)
    walls = [torch.load(out / CHECKPOINT, weights_only=False)["wall"] for out in (ahead, fresh)]
    train_seeds([quick(), quick(seed=1)], [ahead, fresh], resume=True, progress=False)
    for out, wall in zip((ahead, fresh), walls, strict=True):
        summary = json.loads((out / "summary.json").read_text())
        assert wall / 2 < summary["core_time"] < summary["wall_time"] - wall / 2
