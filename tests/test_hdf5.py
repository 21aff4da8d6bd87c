from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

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
        write_dataset(path, broken(), {})
    assert len(read_dataset(path)) == 1


def test_episode_length_mismatch_is_rejected() -> None:
    with pytest.raises(ValueError, match="rewards"):
        Episode(
            obs={}, actions=np.zeros((3, 7)), rewards=np.zeros(2), dones=np.zeros(3), states=np.zeros((3, 1))
        )
