"""BID selection against hand-built cases and loop re-implementations (reference and contract)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.helpers import RunIf
from vla.inference.bid import bid_select

# --------------------------------------------------------------------------------------------------------------
# Loop re-implementations, numpy float64.


def _dist(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=-1).mean())


def reference_bidirectional_sampler(strong, prior, beta, num_mode) -> np.ndarray:
    """`bid_diffusion` `bidirectional_sampler` with weak=None, on given samples, one batch row at a time:
    sort by weighted prior distance and keep num_sample // num_mode, then take the num_sample // 2 + 1
    smallest distances to all survivors (self included), drop the first (the self-distance 0), average,
    add the prior cost and take the first minimum."""
    n_batch, n, _, _ = strong.shape
    out = []
    for b in range(n_batch):
        samples = list(strong[b])
        if prior is not None:
            p = prior.shape[1]
            weights = np.array([beta**i for i in range(p)])
            weights = weights / weights.sum()
            costs = [float((np.linalg.norm(s[:p] - prior[b], axis=-1) * weights).sum()) for s in samples]
            k = n // num_mode
            order = sorted(range(n), key=lambda i: costs[i])[:k]
            prior_cost = [costs[i] for i in order]
        else:
            k = n
            order = list(range(n))
            prior_cost = [0.0] * n
        survivors = [samples[i] for i in order]
        scores = []
        for i in range(k):
            row = sorted(_dist(survivors[i], survivors[j]) for j in range(k))[: k // 2 + 1]
            kept = row[1:]
            pos = float(np.mean(kept)) if kept else float("nan")
            scores.append(prior_cost[i] + pos)
        # torch's min over a row of NaN (k == 1) returns index 0.
        choice = 0 if k == 1 else int(np.argmin(scores))
        out.append(order[choice])
    return np.array(out)


def contract_bid(strong, weak, prior, beta, num_mode) -> np.ndarray:
    """docs/strategies.md "BID" literally, with the negative term indexed by the strong sample."""
    n_batch, n, _, _ = strong.shape
    out = []
    for b in range(n_batch):
        if prior is not None:
            p = prior.shape[1]
            weights = np.array([beta**t for t in range(p)])
            weights /= weights.sum()

            def cost(a, b=b, p=p, weights=weights):
                return float((np.linalg.norm(a[:p] - prior[b], axis=-1) * weights).sum())

            k = max(1, n // num_mode)
            strong_idx = sorted(range(n), key=lambda i: (cost(strong[b, i]), i))[:k]
            weak_idx = [] if weak is None else sorted(range(n), key=lambda i: (cost(weak[b, i]), i))[:k]
        else:

            def cost(a):
                return 0.0

            k = n
            strong_idx = list(range(n))
            weak_idx = [] if weak is None else list(range(n))
        half = k // 2
        scores = []
        for i in strong_idx:
            a = strong[b, i]
            pos = neg = 0.0
            if half:
                others = sorted(_dist(a, strong[b, j]) for j in strong_idx if j != i)
                pos = float(np.mean(others[:half]))
                if weak is not None:
                    neg = float(np.mean(sorted(_dist(a, weak[b, j]) for j in weak_idx)[:half]))
            scores.append(cost(a) + pos - neg)
        out.append(strong_idx[int(np.argmin(scores))])
    return np.array(out)


# --------------------------------------------------------------------------------------------------------------


def _line(values: list[float]) -> torch.Tensor:
    """Samples [1, N, 1, 1] on a line: dist is |difference|."""
    return torch.tensor(values, dtype=torch.float64).reshape(1, -1, 1, 1)


def test_without_prior_picks_the_consensus_sample_lower_index_on_ties() -> None:
    # Pos = mean of the 2 nearest others: 1.5, 1, 1, 1.5, 7.5 -> indices 1 and 2 tie, 1 wins.
    assert bid_select(_line([0.0, 1.0, 2.0, 3.0, 10.0]), None, None).tolist() == [1]
    assert bid_select(_line([10.0, 3.0, 2.0, 1.0, 0.0]), None, None).tolist() == [2]


def _points(xy: list[tuple[float, float]]) -> torch.Tensor:
    """Samples [1, N, 1, 2]: one-step chunks in the plane."""
    return torch.tensor(xy, dtype=torch.float64).reshape(1, -1, 1, 2)


def test_weak_samples_push_the_choice_away() -> None:
    # Two mirror-image clusters: the middles (1 and 4) tie exactly on Pos, so the lower index wins.
    strong = _points([(-5, -0.1), (-5, 0), (-5, 0.1), (5, -0.1), (5, 0), (5, 0.1)])
    assert bid_select(strong, None, None).tolist() == [1]
    # The weak policy lives near the first cluster: its samples are the ones to avoid.
    weak = _points([(-5, 0.05), (-5, -0.05), (-4.9, 0), (-5.1, 0), (-5, 0.2), (-5, -0.2)])
    assert bid_select(strong, weak, None).tolist() == [4]


def test_prior_selects_the_coherent_mode_over_the_majority() -> None:
    gen = torch.Generator().manual_seed(0)
    horizon, dim = 8, 7
    mode_a = torch.linspace(0, 1, horizon)[:, None].expand(horizon, dim)
    mode_b = -mode_a
    # 4 samples near mode A at odd indices, 8 near mode B: without a prior the majority wins.
    members = torch.tensor([0, 1, 0, 1, 0, 1, 0, 1, 0, 0, 0, 0], dtype=torch.bool)
    strong = torch.where(members[:, None, None], mode_a, mode_b) + 0.05 * torch.randn(
        12, horizon, dim, generator=gen
    )
    strong = strong.unsqueeze(0).double()
    assert not members[bid_select(strong, None, None)].item()
    prior = (mode_a[None, 2:6] + 0.01).double()  # previous chunk's tail, aligned to the current step
    choice = bid_select(strong, None, prior, num_mode=3)  # K = 4: exactly mode A survives
    assert members[choice].item()


@pytest.mark.parametrize(
    ("batch", "samples", "horizon", "dim", "prior_len", "num_mode", "beta"),
    [
        (4, 15, 16, 7, None, 3, 0.5),
        (4, 15, 16, 7, 8, 3, 0.5),
        (3, 20, 16, 7, 16, 3, 0.99),
        (2, 9, 5, 3, 2, 2, 0.5),
        (5, 4, 4, 2, 3, 4, 0.5),  # K = 1: the single most coherent sample
        (3, 2, 6, 7, None, 3, 0.5),  # K = N = 2, K // 2 = 1
    ],
)
def test_matches_reference_sampler_without_weak(
    batch, samples, horizon, dim, prior_len, num_mode, beta
) -> None:
    rng = np.random.default_rng(samples * 31 + horizon)
    for _ in range(4):
        strong = rng.normal(size=(batch, samples, horizon, dim))
        prior = None if prior_len is None else rng.normal(scale=0.7, size=(batch, prior_len, dim))
        expected = reference_bidirectional_sampler(strong, prior, beta, num_mode)
        got = bid_select(
            torch.from_numpy(strong),
            None,
            None if prior is None else torch.from_numpy(prior),
            beta=beta,
            num_mode=num_mode,
        )
        assert got.dtype == torch.int64
        np.testing.assert_array_equal(got.numpy(), expected)
        np.testing.assert_array_equal(got.numpy(), contract_bid(strong, None, prior, beta, num_mode))


@pytest.mark.parametrize(
    ("samples", "prior_len", "num_mode"), [(15, 8, 3), (15, None, 3), (7, 4, 1), (5, 2, 2)]
)
def test_matches_contract_with_weak(samples: int, prior_len: int | None, num_mode: int) -> None:
    rng = np.random.default_rng(samples + (prior_len or 0))
    for _ in range(4):
        strong = rng.normal(size=(3, samples, 16, 7))
        weak = rng.normal(scale=1.3, size=(3, samples, 16, 7)) + 0.3
        prior = None if prior_len is None else rng.normal(size=(3, prior_len, 7))
        got = bid_select(
            torch.from_numpy(strong),
            torch.from_numpy(weak),
            None if prior is None else torch.from_numpy(prior),
            num_mode=num_mode,
        )
        np.testing.assert_array_equal(got.numpy(), contract_bid(strong, weak, prior, 0.5, num_mode))


def test_float32_inputs_and_no_mutation() -> None:
    gen = torch.Generator().manual_seed(4)
    strong = torch.randn(6, 20, 16, 7, generator=gen)
    weak = torch.randn(6, 20, 16, 7, generator=gen)
    prior = torch.randn(6, 8, 7, generator=gen)
    kept = (strong.clone(), weak.clone(), prior.clone())
    got = bid_select(strong, weak, prior)
    assert torch.equal(got, bid_select(strong.double(), weak.double(), prior.double()))
    assert all(torch.equal(a, b) for a, b in zip(kept, (strong, weak, prior)))
    assert got.shape == (6,) and got.dtype == torch.int64 and bool(((got >= 0) & (got < 20)).all())


def test_identical_samples_pick_index_zero() -> None:
    strong = torch.ones(2, 6, 4, 3)
    assert bid_select(strong, None, None).tolist() == [0, 0]
    assert bid_select(strong, None, torch.zeros(2, 2, 3)).tolist() == [0, 0]


@pytest.mark.parametrize(
    ("strong", "weak", "prior", "kwargs", "match"),
    [
        (torch.zeros(15, 16, 7), None, None, {}, r"strong.*\(15, 16, 7\)"),
        (torch.zeros(2, 0, 16, 7), None, None, {}, r"strong.*N >= 1.*\(2, 0, 16, 7\)"),
        (torch.zeros(2, 5, 16, 7), torch.zeros(2, 4, 16, 7), None, {}, r"weak.*\(2, 4, 16, 7\)"),
        (torch.zeros(2, 5, 16, 7), None, torch.zeros(2, 17, 7), {}, r"prior.*\(2, 17, 7\)"),
        (torch.zeros(2, 5, 16, 7), None, torch.zeros(3, 4, 7), {}, r"prior.*\(3, 4, 7\)"),
        (torch.zeros(2, 5, 16, 7), None, torch.zeros(2, 4, 6), {}, r"prior.*\(2, 4, 6\)"),
        (torch.zeros(2, 5, 16, 7), None, torch.zeros(2, 0, 7), {}, r"prior.*\(2, 0, 7\)"),
        (torch.zeros(2, 5, 16, 7), None, torch.zeros(2, 4), {}, r"prior.*\(2, 4\)"),
        (torch.zeros(2, 5, 16, 7), None, None, {"num_mode": 0}, "num_mode"),
        (torch.zeros(2, 5, 16, 7), None, None, {"beta": -0.5}, "beta"),
    ],
)
def test_invalid_input_raises(strong, weak, prior, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        bid_select(strong, weak, prior, **kwargs)


@pytest.mark.parametrize("name", ["strong", "weak", "prior"])
def test_non_finite_raises(name: str) -> None:
    tensors = {
        "strong": torch.zeros(2, 5, 8, 7),
        "weak": torch.zeros(2, 5, 8, 7),
        "prior": torch.zeros(2, 3, 7),
    }
    tensors[name].view(-1)[3] = float("nan")
    with pytest.raises(ValueError, match=f"{name} .*finite"):
        bid_select(tensors["strong"], tensors["weak"], tensors["prior"])


@RunIf(cuda=True)
def test_follows_the_input_device() -> None:
    gen = torch.Generator().manual_seed(6)
    strong, weak = torch.randn(4, 15, 16, 7, generator=gen), torch.randn(4, 15, 16, 7, generator=gen)
    prior = torch.randn(4, 8, 7, generator=gen)
    for args in [(strong, None, None), (strong, weak, prior)]:
        # float64 inputs: the chosen index flips across devices only at a tie within ~1e-15
        args = tuple(None if a is None else a.double() for a in args)
        got = bid_select(*(None if a is None else a.cuda() for a in args))
        assert got.device.type == "cuda"
        assert torch.equal(got.cpu(), bid_select(*args))
