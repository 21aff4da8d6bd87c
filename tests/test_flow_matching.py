from __future__ import annotations

import pytest
import torch

from vla.models.flow_matching import euler_integrate, interpolate, sample_flow_time, timestep_buckets
from vla.models.normalizer import Normalizer


def test_flow_time_follows_groot() -> None:
    t = sample_flow_time(200_000, generator=torch.Generator().manual_seed(0))
    # exactly GR00T's map: s in [0, 1] gives t in [(0.999 - 1) / 0.999, 1], a hair below 0 at worst
    assert t.min() >= (0.999 - 1) / 0.999 - 1e-7 and t.max() <= 1
    # s ~ Beta(1.5, 1) has mean 0.6, so E[t] = (0.999 - 0.6) / 0.999
    assert abs(t.mean().item() - (0.999 - 0.6) / 0.999) < 5e-3
    draw = lambda seed: sample_flow_time(10, generator=torch.Generator().manual_seed(seed))  # noqa: E731
    assert torch.equal(draw(0), draw(0)) and not torch.equal(draw(0), draw(1))


def test_interpolation_and_target() -> None:
    a, n = torch.randn(4, 16, 7), torch.randn(4, 16, 7)
    t = torch.tensor([0.0, 0.25, 0.5, 1.0])
    x_t, v = interpolate(a, n, t)
    torch.testing.assert_close(x_t[0], n[0])
    torch.testing.assert_close(x_t[3], a[3])
    torch.testing.assert_close(x_t[1], 0.75 * n[1] + 0.25 * a[1])
    torch.testing.assert_close(v, a - n)


def test_euler_recovers_the_action_under_the_true_velocity() -> None:
    a, n = torch.randn(3, 16, 7), torch.randn(3, 16, 7)
    out = euler_integrate(lambda x, t: a - n, n, num_steps=4)  # straight-line flow: exact
    torch.testing.assert_close(out, a)
    seen = []
    euler_integrate(lambda x, t: seen.append(t[0].item()) or torch.zeros_like(x), n, 4)
    assert seen == [0.0, 0.25, 0.5, 0.75]
    with pytest.raises(ValueError):
        euler_integrate(lambda x, t: x, n, 0)


def test_timestep_buckets() -> None:
    assert timestep_buckets(torch.tensor([0.0, 0.5, 0.9999, 1.0])).tolist() == [0, 500, 999, 999]


@pytest.mark.parametrize("mode", ["min_max", "mean_std"])
def test_normalizer_round_trip_and_state_dict(mode: str) -> None:
    data = torch.randn(500, 7) * torch.arange(1, 8) + 3
    data[:, 3] = 2.0  # a constant dim must not blow up
    norm = Normalizer(7, mode).fit(data)
    z = norm.normalize(data)
    if mode == "min_max":
        assert z[:, [0, 1, 2, 4, 5, 6]].min() >= -1 - 1e-5 and z.max() <= 1 + 1e-5
    torch.testing.assert_close(norm.unnormalize(z), data, atol=1e-4, rtol=1e-5)
    restored = Normalizer(7, mode)
    restored.load_state_dict(norm.state_dict())
    torch.testing.assert_close(restored.normalize(data), z)


def test_normalizer_must_be_fitted() -> None:
    with pytest.raises(RuntimeError, match="fit"):
        Normalizer(3).normalize(torch.zeros(1, 3))
    with pytest.raises(ValueError, match="mode"):
        Normalizer(3, "zscore")
