from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from vla.data.hdf5 import Episode, read_dataset, read_env_args, write_dataset


def make_episode(length: int, seed: int) -> Episode:
    rng = np.random.default_rng(seed)
    return Episode(
        obs={
            "robot0_eef_pos": rng.normal(size=(length, 3)),
            "agentview_image": rng.integers(0, 255, (length, 8, 8, 3), dtype=np.uint8),
        },
        actions=rng.uniform(-1, 1, (length, 7)),
        rewards=np.zeros(length),
        dones=np.r_[np.zeros(length - 1), 1],
        states=rng.normal(size=(length, 5)),
    )


def test_robomimic_layout_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "d.hdf5"
    eps = [make_episode(n, i) for i, n in enumerate([5, 7, 3])]
    assert (
        write_dataset(path, eps, {"env_name": "Lift", "type": 1, "env_kwargs": {}}, valid_fraction=0.34) == 3
    )
    with h5py.File(path) as f:
        assert set(f["data/demo_0"].keys()) == {"obs", "actions", "rewards", "dones", "states"}
        assert f["data"].attrs["total"] == 15
        assert f["data/demo_1"].attrs["num_samples"] == 7
        assert f["data/demo_0/obs/agentview_image"].compression == "gzip"
        assert [n.decode() for n in f["mask/valid"][()]] == ["demo_0"]
    back = read_dataset(path)
    for a, b in zip(eps, back, strict=True):
        np.testing.assert_allclose(a.actions, b.actions, rtol=1e-6)
        np.testing.assert_array_equal(a.obs["agentview_image"], b.obs["agentview_image"])
    assert read_env_args(path)["env_name"] == "Lift"
    assert not list(tmp_path.glob(".*tmp*")), "temporary file left behind"


def test_demo_order_is_numeric(tmp_path: Path) -> None:
    path = tmp_path / "d.hdf5"
    eps = [make_episode(2 + i, i) for i in range(12)]
    write_dataset(path, eps, {})
    assert [len(e) for e in read_dataset(path)] == [2 + i for i in range(12)]


def test_missing_key_and_file_are_named(tmp_path: Path) -> None:
    path = tmp_path / "d.hdf5"
    write_dataset(path, [make_episode(3, 0)], {})
    with pytest.raises(ValueError, match="object-state"):
        read_dataset(path, ["object-state"])
    with pytest.raises(FileNotFoundError, match=r"nope\.hdf5"):
        read_dataset(tmp_path / "nope.hdf5")


def test_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "d.hdf5"
    write_dataset(path, [make_episode(3, 0)], {})

    def broken():
        yield make_episode(3, 1)
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        write_dataset(path, broken(), {}, overwrite=True)
    assert len(read_dataset(path)) == 1


def test_episode_length_mismatch_is_rejected() -> None:
    with pytest.raises(ValueError, match="rewards"):
        Episode(
            obs={}, actions=np.zeros((3, 7)), rewards=np.zeros(2), dones=np.zeros(3), states=np.zeros((3, 1))
        )


def test_reads_a_file_laid_out_as_robomimic_documents(tmp_path: Path) -> None:
    """A file written with h5py directly in robomimic's documented layout (next_obs, masks, env_args)."""
    import json

    from vla.data.datamodule import DemoDataModule

    path = tmp_path / "robomimic.hdf5"
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(
            {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20}}
        )
        total = 0
        for i, n in enumerate([6, 4, 5]):
            demo = data.create_group(f"demo_{i}")
            demo.attrs["num_samples"] = n
            demo.attrs["model_file"] = "<mujoco/>"
            demo.create_dataset("actions", data=rng.uniform(-1, 1, (n, 7)))
            demo.create_dataset("rewards", data=np.r_[np.zeros(n - 1), 1.0])
            demo.create_dataset("dones", data=np.r_[np.zeros(n - 1), 1].astype(np.int64))
            demo.create_dataset("states", data=rng.normal(size=(n, 32)))
            for group in ("obs", "next_obs"):
                g = demo.create_group(group)
                g.create_dataset("robot0_eef_pos", data=rng.normal(size=(n, 3)))
                g.create_dataset("object", data=rng.normal(size=(n, 10)))
                g.create_dataset("agentview_image", data=rng.integers(0, 255, (n, 8, 8, 3), dtype=np.uint8))
            total += n
        data.attrs["total"] = total
        mask = f.create_group("mask")
        mask.create_dataset("train", data=np.array([b"demo_0", b"demo_1"]))
        mask.create_dataset("valid", data=np.array([b"demo_2"]))
    eps = read_dataset(path, ["robot0_eef_pos", "object"])
    assert [len(e) for e in eps] == [6, 4, 5]
    assert read_env_args(path)["env_name"] == "Lift"
    dm = DemoDataModule(
        dataset_path=str(path),
        obs_keys=["eef_pos", "object"],
        horizon=4,
        num_demos=3,
        val_fraction=0.34,
        batch_size=4,
    )
    dm.setup()
    assert dm.spec.state_dims == {"eef_pos": 3, "object": 10} and dm.spec.action_dim == 7
    assert len(dm.train_set) + len(dm.val_set) == 15
    assert next(iter(dm.train_dataloader()))["obs"]["instruction"][0] == "lift the red cube"


def test_chunks_pad_with_the_last_action_and_mask_it() -> None:
    from vla.data.chunks import ChunkDataset

    ep = make_episode(3, 0)
    ds = ChunkDataset([ep, make_episode(2, 1)], ["robot0_eef_pos"], horizon=4)
    assert len(ds) == 5
    item = ds[1]  # episode 0, step 1: actions 1, 2, then the last action (2) repeated
    np.testing.assert_allclose(item["actions"][:2].numpy(), ep.actions[1:3], rtol=1e-6)
    np.testing.assert_allclose(item["actions"][2:].numpy(), ep.actions[[2, 2]], rtol=1e-6)
    assert item["action_mask"].tolist() == [True, True, False, False]
    assert ds[3]["action_mask"].tolist() == [True, True, False, False]  # episode 1 starts afresh
    np.testing.assert_allclose(
        ds[3]["obs"]["robot0_eef_pos"].numpy(), make_episode(2, 1).obs["robot0_eef_pos"][0], rtol=1e-6
    )
    with pytest.raises(ValueError, match="horizon"):
        ChunkDataset([ep], ["robot0_eef_pos"], horizon=0)


def test_a_batch_gathered_at_once_is_the_rows_collated_one_by_one() -> None:
    from torch.utils.data import DataLoader, default_collate

    from vla.data.chunks import ChunkDataset, collate_batch
    from vla.data.feature_cache import EpisodeFeatures

    rng = np.random.default_rng(3)
    episodes = [make_episode(n, s) for s, n in enumerate((4, 2, 5))]
    features = [  # token counts that differ between episodes, so rows are padded
        EpisodeFeatures(rng.normal(size=(len(e), k, 6)).astype(np.float16), rng.random((len(e), k)) > 0.3)
        for e, k in zip(episodes, (3, 5, 2), strict=True)
    ]
    ds = ChunkDataset(
        episodes, ["robot0_eef_pos"], 3, ["a", "b", "c"], ["agentview_image"], features=features
    )
    rows = [7, 0, 5, 5, 10, 4]
    whole, one_by_one = ds.__getitems__(rows), default_collate([ds[i] for i in rows])
    assert whole["obs"]["instruction"] == one_by_one["obs"]["instruction"] == ["c", "a", "b", "b", "c", "b"]
    for key in ("robot0_eef_pos", "agentview_image", "vl_tokens", "vl_mask"):
        assert torch.equal(whole["obs"][key], one_by_one["obs"][key]), key
    for key in ("actions", "action_mask"):
        assert torch.equal(whole[key], one_by_one[key]), key
    loader = DataLoader(ds, batch_size=4, collate_fn=collate_batch)
    assert [b["obs"]["vl_tokens"].shape[0] for b in loader] == [4, 4, 3]
