"""AAC kernel against hand-built cases and a loop re-implementation of the contract's formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tests.helpers import RunIf
from vla.inference.aac import aac_diagnostics, select_chunk_size

# --------------------------------------------------------------------------------------------------------------
# Reference: plain numpy loops, float64, written from docs/strategies.md ("AAC") step by step.


def _quat(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = v / angle
    return np.concatenate([[math.cos(angle / 2)], axis * math.sin(angle / 2)])


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w0, x0, y0, z0 = b
    return np.array(
        [
            w1 * w0 - x1 * x0 - y1 * y0 - z1 * z0,
            w1 * x0 + x1 * w0 + y1 * z0 - z1 * y0,
            w1 * y0 - x1 * z0 + y1 * w0 + z1 * x0,
            w1 * z0 + x1 * y0 - y1 * x0 + z1 * w0,
        ]
    )


def _gauss(x: np.ndarray, eps: float) -> float:
    if x.shape[0] == 1:
        return 0.0
    cov = np.cov(x, rowvar=False) + eps * np.eye(3)
    sign, logdet = np.linalg.slogdet(cov)
    assert sign > 0
    return 0.5 * (3 * math.log(2 * math.pi * math.e) + logdet)


def reference_aac(chunks, raw=None, alpha=3.0, gripper_weight=0.2, min_chunk=2, eps=1e-6) -> dict:
    chunks = np.asarray(chunks, dtype=np.float64)
    raw = chunks if raw is None else np.asarray(raw, dtype=np.float64)
    n_batch, _, horizon, _ = chunks.shape
    out = {"entropy": [], "mean_entropy": [], "h_entropy": [], "xi": [], "chunk_size": []}
    for b in range(n_batch):
        entropy = []
        for t in range(horizon):
            e_pos = _gauss(chunks[b, :, t, 0:3], eps)
            e_rot = _gauss(chunks[b, :, t, 3:6], eps)
            p = float(np.mean(raw[b, :, t, 6] > 0))
            p = min(max(p, 1e-9), 1 - 1e-9)
            e_grip = -(p * math.log(p) + (1 - p) * math.log(1 - p))
            entropy.append(e_pos + e_rot + e_grip)
        mean_entropy = [float(np.mean(entropy[:h])) for h in range(1, horizon + 1)]
        best_h, best_jump = None, -math.inf
        for h in range(1, horizon):  # jump Ebar_{h+1} - Ebar_h, first maximum wins
            jump = mean_entropy[h] - mean_entropy[h - 1]
            if jump > best_jump:
                best_h, best_jump = h, jump
        h_entropy = max(best_h, min_chunk)

        r = raw[b, 0]
        xi = horizon
        for k in range(min_chunk, horizon + 1):
            translation = float(np.linalg.norm(r[:k, 0:3].sum(axis=0)))
            q = np.array([1.0, 0.0, 0.0, 0.0])
            for i in range(k):
                q = _qmul(_quat(r[i, 3:6]), q)
            rotation = 2 * math.acos(min(max(q[0], -1.0), 1.0))
            grip = r[:k, 6] > 0
            toggled = any(grip[i] != grip[i - 1] for i in range(1, k))
            if translation + rotation + gripper_weight * toggled > alpha:
                xi = k
                break
        out["entropy"].append(entropy)
        out["mean_entropy"].append(mean_entropy)
        out["h_entropy"].append(h_entropy)
        out["xi"].append(xi)
        out["chunk_size"].append(max(xi, h_entropy))
    return {key: np.array(val) for key, val in out.items()}


# --------------------------------------------------------------------------------------------------------------


def _moving_base(horizon: int, step: float = 2.0) -> torch.Tensor:
    """One chunk [H, 7] that translates `step` per step along x (so m(2) = 2 * step)."""
    base = torch.zeros(horizon, 7, dtype=torch.float64)
    base[:, 0] = step
    base[:, 6] = -1.0
    return base


@pytest.mark.parametrize("min_chunk", [2, 3, 5])
def test_identical_samples_with_large_motion_give_min_chunk(min_chunk: int) -> None:
    gen = torch.Generator().manual_seed(0)
    base = torch.randn(16, 7, generator=gen, dtype=torch.float64)
    base[:, 0] += 5.0  # m(k) >= 5k - noise > alpha for every k
    base[:, 6] = -1.0
    chunks = base.expand(3, 20, 16, 7)
    diag = aac_diagnostics(chunks, min_chunk=min_chunk)
    assert torch.all(diag.chunk_size == min_chunk)
    assert torch.all(diag.xi == min_chunk)
    # A flat entropy curve has exact zero jumps; the first maximum is h = 1, floored to min_chunk.
    assert torch.all(diag.mean_entropy == diag.mean_entropy[:, :1])
    assert torch.all(diag.h_entropy == min_chunk)


@pytest.mark.parametrize("jump_at", [3, 7, 12])
def test_stops_before_a_high_entropy_tail(jump_at: int) -> None:
    gen = torch.Generator().manual_seed(jump_at)
    base = _moving_base(16)  # m(2) = 4 > alpha = 3: xi = min_chunk, the entropy rule decides
    noise = torch.randn(2, 20, 16, 7, generator=gen, dtype=torch.float64)
    noise[..., 6] = 0.0
    scale = torch.full((16,), 1e-3, dtype=torch.float64)
    scale[jump_at:] = 1.0
    chunks = base + noise * scale[:, None]
    diag = aac_diagnostics(chunks)
    assert torch.all(diag.xi == 2)
    assert torch.all(diag.h_entropy == jump_at)
    assert torch.all(select_chunk_size(chunks) == jump_at)


@pytest.mark.parametrize("flip_at", [4, 9])
def test_reacts_to_samples_disagreeing_on_the_gripper(flip_at: int) -> None:
    chunks = _moving_base(16).expand(2, 10, 16, 7).clone()
    chunks[:, 5:, flip_at:, 6] = 1.0  # half of the samples close the gripper from step flip_at on
    diag = aac_diagnostics(chunks)
    assert torch.allclose(diag.entropy_grip[:, flip_at:], torch.tensor(math.log(2.0), dtype=torch.float64))
    assert torch.all(diag.h_entropy == flip_at)
    assert torch.all(diag.chunk_size == flip_at)


def test_single_sample_follows_the_authors_float64_gripper_entropy() -> None:
    # With N = 1 the Gaussian terms are 0, and p in {0, 1} is clipped to 1e-9 or 1 - 1e-9, whose float64
    # entropies differ by ~5.6e-16 (open > closed): the authors' h_E is then the step before the gripper
    # first opens after being closed. Checked against their action_entropy_v2.py.
    chunks = _moving_base(16).expand(4, 1, 16, 7).clone()
    chunks[..., 6] = 1.0
    for row, open_at in enumerate([3, 6, 11]):
        chunks[row, 0, open_at:, 6] = -1.0
    diag = aac_diagnostics(chunks, alpha=1e3)
    assert diag.h_entropy.tolist() == [3, 6, 11, 2]  # the last row never opens: flat curve, h = 1 -> 2
    assert diag.xi.tolist() == [16] * 4


def test_exactly_tied_jumps_go_to_the_first() -> None:
    # N = 1, closed steps (1) have entropy lo, open ones hi = lo + D: the jumps at h = 6 and h = 14 are both
    # D / 42 in exact arithmetic (D/6/7 and 5D/14/15); the first maximum must win, not rounding.
    closed = torch.tensor([0, 0, 0, 0, 0, 1, 0, 0, 1, 0, 1, 0, 1, 1, 0, 1], dtype=torch.bool)
    chunks = _moving_base(16).expand(1, 1, 16, 7).clone()
    chunks[0, 0, :, 6] = torch.where(closed, 1.0, -1.0)
    assert aac_diagnostics(chunks, alpha=1e3).h_entropy.item() == 6


def test_gripper_toggle_in_the_motion_bound() -> None:
    chunks = torch.zeros(1, 4, 16, 7, dtype=torch.float64)
    chunks[..., 6] = -1.0
    chunks[:, :, 6:, 6] = 1.0  # sample 0 closes at step 6: toggle counted for k >= 7
    assert aac_diagnostics(chunks, alpha=0.1).xi.item() == 7
    assert aac_diagnostics(chunks, alpha=0.3).xi.item() == 16  # 0.2 * toggle never exceeds 0.3
    assert aac_diagnostics(chunks, alpha=0.3, gripper_weight=1.0).xi.item() == 7


def test_motion_bound_is_strict() -> None:
    chunks = torch.zeros(1, 3, 16, 7, dtype=torch.float64)
    chunks[..., 6] = -1.0
    chunks[..., 0] = 1.5  # m(2) = 3.0 exactly: not > alpha = 3, so xi = 3
    diag = aac_diagnostics(chunks)
    assert diag.motion[0, 1].item() == 3.0
    assert diag.xi.item() == 3


def test_rotation_composes_quaternions_without_sign_canonicalization() -> None:
    chunks = torch.zeros(1, 3, 16, 7, dtype=torch.float64)
    chunks[..., 6] = -1.0
    chunks[..., 5] = 0.45  # 0.45 rad about z per step: angle(k) = 0.45 k
    assert aac_diagnostics(chunks).xi.item() == 7  # 3.15 > 3 >= 2.7
    chunks[..., 5] = 0.0
    chunks[..., 3] = 1.0  # 1 rad about x per step: the angle passes pi and keeps growing up to 2 pi
    diag = aac_diagnostics(chunks, alpha=5.5)
    assert diag.xi.item() == 6
    assert torch.allclose(diag.motion[0, :6], torch.arange(1.0, 7.0, dtype=torch.float64))


def test_paper_variant_can_execute_a_single_step() -> None:
    chunks = torch.zeros(2, 5, 8, 7, dtype=torch.float64)
    chunks[..., 0] = 1.0
    assert torch.all(select_chunk_size(chunks, min_chunk=1, gripper_weight=1.0, alpha=0.5) == 1)


def test_single_sample_and_all_closed_grippers_are_finite() -> None:
    gen = torch.Generator().manual_seed(1)
    chunks = torch.randn(3, 1, 16, 7, generator=gen)
    chunks[..., 6] = 1.0
    diag = aac_diagnostics(chunks)
    for name, value in diag._asdict().items():
        assert torch.isfinite(value.to(torch.float64)).all(), name
    assert torch.all(diag.entropy_pos == 0) and torch.all(diag.entropy_rot == 0)
    assert torch.all((diag.chunk_size >= 2) & (diag.chunk_size <= 16))
    closed = torch.randn(3, 20, 16, 7, generator=gen)
    closed[..., 6] = 1.0
    assert torch.isfinite(aac_diagnostics(closed.float()).entropy).all()


@pytest.mark.parametrize(
    ("batch", "samples", "horizon", "alpha", "min_chunk"),
    [(4, 20, 16, 3.0, 2), (3, 2, 16, 2.0, 2), (2, 7, 5, 1.0, 1), (5, 3, 2, 0.5, 2), (2, 20, 16, 4.0, 4)],
)
def test_matches_loop_reference(batch: int, samples: int, horizon: int, alpha: float, min_chunk: int) -> None:
    rng = np.random.default_rng(batch * 100 + samples * 10 + horizon)
    for _ in range(3):
        chunks = rng.normal(size=(batch, samples, horizon, 7)) * rng.uniform(
            0.05, 1.0, size=(1, 1, horizon, 7)
        )
        raw = chunks * 0.4 + rng.normal(scale=0.05, size=chunks.shape)
        raw[..., 6] = rng.normal(size=raw.shape[:-1]) + rng.normal(size=(batch, 1, horizon))
        expected = reference_aac(chunks, raw, alpha=alpha, min_chunk=min_chunk)
        diag = aac_diagnostics(
            torch.from_numpy(chunks), torch.from_numpy(raw), alpha=alpha, min_chunk=min_chunk
        )
        np.testing.assert_allclose(diag.entropy.numpy(), expected["entropy"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(diag.mean_entropy.numpy(), expected["mean_entropy"], rtol=1e-9, atol=1e-9)
        for key in ("h_entropy", "xi", "chunk_size"):
            np.testing.assert_array_equal(getattr(diag, key).numpy(), expected[key], err_msg=key)


def test_default_raw_is_chunks_and_raw_drives_gripper_and_motion() -> None:
    gen = torch.Generator().manual_seed(2)
    chunks = torch.randn(2, 6, 16, 7, generator=gen, dtype=torch.float64) * 0.01
    assert torch.equal(select_chunk_size(chunks), select_chunk_size(chunks, chunks.clone()))
    raw = chunks.clone()
    raw[:, :, :, 0] = 2.0  # big raw motion: xi = 2 from raw only
    raw[:, :3, 10:, 6] = 1.0  # raw gripper disagreement from step 10 on
    raw[:, 3:, :, 6] = -1.0
    diag = aac_diagnostics(chunks, raw)
    assert torch.all(diag.xi == 2)
    assert torch.allclose(diag.entropy_grip[:, 10:], torch.tensor(math.log(2.0), dtype=torch.float64))
    assert torch.equal(diag.entropy_pos, aac_diagnostics(chunks).entropy_pos)


def test_float32_matches_float64_and_inputs_untouched() -> None:
    rng = np.random.default_rng(3)
    chunks = torch.from_numpy(rng.normal(size=(6, 20, 16, 7)).astype(np.float32))
    kept = chunks.clone()
    diag32 = aac_diagnostics(chunks)
    diag64 = aac_diagnostics(chunks.double())
    assert torch.equal(chunks, kept)
    assert diag32.chunk_size.dtype == torch.int64 and diag32.entropy.dtype == torch.float64
    assert torch.equal(diag32.chunk_size, diag64.chunk_size)
    assert torch.allclose(diag32.entropy, diag64.entropy)
    assert torch.equal(select_chunk_size(chunks), diag32.chunk_size)


@pytest.mark.parametrize(
    ("chunks", "kwargs", "match"),
    [
        (torch.zeros(20, 16, 7), {}, r"chunks.*\(20, 16, 7\)"),
        (torch.zeros(1, 20, 16, 6), {}, r"chunks.*\(1, 20, 16, 6\)"),
        (torch.zeros(1, 0, 16, 7), {}, r"chunks.*N >= 1.*\(1, 0, 16, 7\)"),
        (torch.zeros(1, 4, 1, 7), {}, r"chunks.*H >= 2.*\(1, 4, 1, 7\)"),
        (torch.zeros(1, 4, 8, 7), {"raw": torch.zeros(1, 4, 7, 7)}, r"raw.*\(1, 4, 7, 7\)"),
        (torch.zeros(1, 4, 8, 7), {"min_chunk": 9}, "min_chunk"),
        (torch.zeros(1, 4, 8, 7), {"min_chunk": 0}, "min_chunk"),
        (torch.zeros(1, 4, 8, 7), {"eps": 0.0}, "eps"),
        (torch.zeros(1, 4, 8, 7), {"alpha": float("nan")}, "alpha"),
        (torch.zeros(1, 4, 8, 7, dtype=torch.long), {}, "chunks"),
    ],
)
def test_invalid_input_raises(chunks: torch.Tensor, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        select_chunk_size(chunks, **kwargs)


@pytest.mark.parametrize("name", ["chunks", "raw"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_raises(name: str, bad: float) -> None:
    chunks, raw = torch.zeros(2, 4, 8, 7), torch.zeros(2, 4, 8, 7)
    (chunks if name == "chunks" else raw)[1, 2, 3, 4] = bad
    with pytest.raises(ValueError, match=rf"{name} .*finite.*\(2, 4, 8, 7\)"):
        select_chunk_size(chunks, raw)


@RunIf(cuda=True)
def test_follows_the_input_device() -> None:
    """Floats agree to tolerance across devices, not bit for bit; the integer h* (and xi) is compared exactly on
    float64 inputs, where a flip needs a tie within ~1e-15 (random inputs have none)."""
    gen = torch.Generator().manual_seed(5)
    chunks, raw = torch.randn(4, 20, 16, 7, generator=gen), torch.randn(4, 20, 16, 7, generator=gen)
    cpu = aac_diagnostics(chunks, raw)
    gpu = aac_diagnostics(chunks.cuda(), raw.cuda())
    assert gpu.chunk_size.device.type == "cuda"
    torch.testing.assert_close(gpu.entropy.cpu(), cpu.entropy, rtol=1e-6, atol=1e-9)
    cpu64 = aac_diagnostics(chunks.double(), raw.double())
    gpu64 = aac_diagnostics(chunks.double().cuda(), raw.double().cuda())
    assert torch.equal(gpu64.chunk_size.cpu(), cpu64.chunk_size) and torch.equal(gpu64.xi.cpu(), cpu64.xi)
