"""The entropy probe on inputs whose answer is known: the states it draws, the summary's slopes, and the
invariance that rules min-max normalization out as a cause of a sloped profile."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from vla.data.hdf5 import Episode
from vla.eval.entropy_probe import entropy_terms, probe_states, summarize_terms
from vla.models.mlp_head import MLPHeadConfig
from vla.policy import FlowPolicy, PolicyConfig
from vla.report.probe import probe_table
from vla.types import DataSpec


def episode(length: int, close_at: int) -> Episode:
    actions = np.zeros((length, 7), np.float32)
    actions[:, 0] = np.linspace(1.0, 0.1, length)  # the arm slows down toward its target
    actions[:, 6] = np.where(np.arange(length) >= close_at, 1.0, -1.0)
    obs = {"a": np.random.default_rng(length).normal(size=(length, 3)).astype(np.float32)}
    zeros = np.zeros(length)
    return Episode(obs, actions, zeros, zeros, np.zeros((length, 2)))


def test_probe_states_have_a_full_chunk_ahead_and_the_demos_phase() -> None:
    episodes = [episode(20, close_at=10), episode(6, close_at=3)]  # the second is shorter than H: unused
    states = probe_states(episodes, ["a"], horizon=8, num_states=100, seed=0)
    assert len(states.phases) == 13  # steps 0..12 of the first demo, all of them (fewer than asked)
    assert states.demo_chunks.shape == (13, 8, 7)
    assert (
        states.phases[0] == "approach" and states.phases[5] == "contact" and states.phases[-1] == "transport"
    )
    np.testing.assert_array_equal(states.obs["a"], episodes[0].obs["a"][:13])
    with pytest.raises(ValueError, match="at least 30 steps"):
        probe_states(episodes, ["a"], horizon=30, num_states=4)


def test_summary_slopes_and_changes_of_known_curves() -> None:
    t = np.arange(8, dtype=float)
    terms = {
        "entropy": np.stack([-0.5 * t, -0.5 * t + 1.0]),  # falls 0.5 per step
        "entropy_pos": np.stack([np.log(8 - t), np.log(8 - t)]),
        "mean_motion": np.stack([8 - t, 8 - t]),
    }
    rows = summarize_terms(terms, ["approach", "transport"])
    assert [r["phase"] for r in rows] == ["all", "approach", "transport"]
    assert rows[0]["entropy"]["slope"] == pytest.approx(-0.5) and rows[0]["entropy"][
        "change"
    ] == pytest.approx(-3.5)
    assert rows[1]["states"] == 1 and rows[1]["entropy"]["mean"][0] == 0.0
    assert rows[0]["r_entropy_pos_log_motion"] == pytest.approx(1.0, abs=1e-4)  # entropy tracks the motion


def test_normalization_shifts_the_entropy_but_not_its_slope() -> None:
    torch.manual_seed(0)
    spec = DataSpec({"a": 3}, action_dim=7)
    policy = FlowPolicy(PolicyConfig(state_keys=["a"], horizon=8, head=MLPHeadConfig(hidden_dim=32)), spec)
    policy.fit_normalizers(torch.randn(100, 3), torch.rand(100, 7) * 4 - 1)
    policy.eval()
    states = probe_states([episode(30, close_at=15)], ["a"], horizon=8, num_states=10)
    terms = entropy_terms(policy, states, num_samples=8, flow_steps=2)
    assert terms["entropy"].shape == (10, 8)
    offset = terms["entropy_raw"] - terms["entropy"]  # a per-dimension affine map: a constant shift
    np.testing.assert_allclose(offset, offset[0, 0], atol=1e-4)  # up to AAC's eps = 1e-6 regularizer
    assert policy.cfg.num_inference_steps == 4  # the probe's flow steps do not leak into the policy
    rows = summarize_terms(terms, states.phases)
    assert rows[0]["entropy"]["slope"] == pytest.approx(rows[0]["entropy_raw"]["slope"], abs=1e-5)
    table = probe_table({"rows": [{"checkpoint": "tiny", "flow_steps": 2, **rows[0]}]})
    assert table[2].startswith("| tiny | 2 | all | 10 |")


def test_study_variants_train_with_the_benchmark_recipe_and_their_own_demos(tmp_path) -> None:
    from vla.eval.entropy_probe import study_jobs

    jobs = study_jobs(
        tmp_path,
        "Lift",
        "robosuite_benchmark_single",
        {"smooth_path": ["data.collect.noise.path_std=0.02"], "dit_head": ["model=groot_small"]},
        "data/demos/Lift.hdf5",
        python="python",
    )
    smooth, dit = (j.argv for j in jobs)
    assert [j.name for j in jobs] == ["train_smooth_path", "train_dit_head"]
    assert f"data.dataset_path={tmp_path}/demos/smooth_path.hdf5" in smooth  # new demos: a file of its own
    assert "data.dataset_path=data/demos/Lift.hdf5" in dit and dit[-1] == "model=groot_small"
    assert "experiment=robosuite_benchmark_single" in dit and "env.task=Lift" in dit
    assert jobs[0].done == tmp_path / "train" / "smooth_path" / "done.json"


def test_the_entropy_study_config_composes_and_variants_null_probes_the_policy_alone(tmp_path: Path) -> None:
    """`variants=null` is the documented way to probe the benchmark policy alone (an empty dict `{}` would
    merge into the defaults, not clear them), and every default variant's training composes."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from tests.conftest import CONFIG_DIR, compose_train
    from vla.eval.entropy_probe import study_jobs

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        assert compose("entropy_study", overrides=["variants=null"]).variants is None
        assert len(compose("entropy_study", overrides=["variants={}"]).variants) == 4  # merged, not cleared
        cfg = compose("entropy_study")
    variants = OmegaConf.to_container(cfg.variants)
    jobs = study_jobs(tmp_path, cfg.task, cfg.experiment, variants, str(tmp_path / "Lift.hdf5"))
    assert [j.name for j in jobs] == [f"train_{n}" for n in variants]
    for job, name in zip(jobs, variants, strict=True):
        overrides = [a for a in job.argv[2:] if not a.startswith("hydra.")]
        train = compose_train(overrides, tmp_path)
        assert train.env.task == "Lift" and train.data.collect.workers == 1
        own_demos = name != "dit_head"  # the variants that change the demonstrations collect their own
        assert train.data.dataset_path.endswith(f"demos/{name}.hdf5") == own_demos
