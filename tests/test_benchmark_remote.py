"""A grid evaluating policies served elsewhere (issue #42, `policy_source=remote`): no training, every
evaluation names the served policy's address, and what a served policy cannot be is refused up front."""

from __future__ import annotations

import pytest

from tests.test_benchmark import compose_benchmark
from vla.benchmark import plan
from vla.grid import BenchmarkConfig

PART = {
    "strategies": ["fixed", "aac"],
    "tasks": ["Lift", "Stack"],
    "conditions": ["nominal"],
    "train_seeds": [0],
    "noise_seeds": [0, 1],
    "episodes": 5,
}


def grid(**extra) -> BenchmarkConfig:
    fields = {"root": "/tmp/remote-grid", "experiment": "lift_lowdim", "conditions": {"nominal": None}}
    return BenchmarkConfig(**{**fields, "parts": {"main": dict(PART)}, **extra})


def test_a_remote_grid_trains_nothing_and_every_evaluation_drives_the_served_policy() -> None:
    jobs = plan(grid(policy_source="remote", remote={"all": "ws://robot-lab:8000"}))
    assert [j.name for j in jobs] == ["main_nominal_seed0_noise0", "main_nominal_seed0_noise1"]
    for job in jobs:
        assert "remote=ws://robot-lab:8000" in job.argv
        assert not [a for a in job.argv if a.startswith("ckpt_path=")]
        assert job.after == [] and job.inputs == []


def test_the_default_grid_still_trains_and_reads_its_checkpoint() -> None:
    jobs = plan(grid())
    assert [j.name for j in jobs][:1] == ["train_seed0"]
    assert all(j.after == ["train_seed0"] and j.inputs for j in jobs[1:])


def test_one_address_per_policy_of_a_grid_with_policies() -> None:
    policies = {"Lift": [], "Stack": []}
    remote = {"Lift": "ws://a:1", "Stack": "wss://b:2"}
    jobs = plan(grid(policies=policies, policy_source="remote", remote=remote))
    by_policy = {j.name.rsplit("_", 1)[-1]: j.argv for j in jobs}
    assert "remote=ws://a:1" in by_policy["Lift"] and "remote=wss://b:2" in by_policy["Stack"]


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ({"policy_source": "served"}, r"policy_source must be 'train' or 'remote', got 'served'"),
        ({"policy_source": "remote"}, r"needs a ws:// or wss:// address for \['all'\]"),
        ({"policy_source": "remote", "remote": {"all": "http://x:1"}}, r"ws:// or wss:// address"),
        ({"remote": {"all": "ws://x:1"}}, r"addresses given, but policy_source is 'train'"),
        (
            {
                "policy_source": "remote",
                "remote": {"all": "ws://x:1"},
                "parts": {"main": {**PART, "train_seeds": [0, 1]}},
            },
            r"training seeds \[0, 1\], but a served policy is one policy",
        ),
        (
            {
                "policy_source": "remote",
                "remote": {"all": "ws://x:1"},
                "parts": {"main": {**PART, "checkpoint": "epoch_039.ckpt"}},
            },
            r"parts \['main'\] sweep checkpoints",
        ),
    ],
)
def test_what_a_served_policy_cannot_be_is_refused(extra: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        grid(**extra)


def test_the_command_line_names_the_source_and_the_address() -> None:
    """`grid=cpu_subset policy_source=remote remote={all:ws://...}`: cpu_subset trains two seeds, refused."""
    with pytest.raises(ValueError, match=r"training seeds \[0, 1\]"):
        compose_benchmark(["grid=cpu_subset", "policy_source=remote", "remote={all:'ws://h:1'}"])
