"""What AAC's action entropy measures: E(t) of a trained policy's N sampled chunks on demonstration states,
split into its terms, per gripper phase, and under controlled changes, so each candidate cause of a
profile that falls along the chunk is tested rather than guessed:

- the number of flow-matching steps (the sampler, at inference time: no retraining);
- the units (the env's raw action space against the min-max normalized one AAC uses; a per-dimension
  affine map shifts a Gaussian entropy by a constant, so it cannot change the slope);
- the action's magnitude (a spread proportional to the motion makes E fall as the arm slows near its
  target: the scale-free entropy E_pos - 3 log |mean translation| removes that);
- the head and the demonstrations, by probing checkpoints trained differently on the same states.

A replan's phase is what the demonstration does with the gripper over the chunk (approach: open
throughout, contact: it opens or closes, transport: closed throughout), as in the rollouts' records.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vla.data.hdf5 import Episode
from vla.inference.aac import aac_diagnostics
from vla.inference.strategies import gripper_phase
from vla.policy import FlowPolicy

PHASES = ("all", "approach", "contact", "transport")
TERMS = ("entropy", "entropy_pos", "entropy_rot", "entropy_grip", "entropy_raw", "scale_free_pos")


@dataclass
class ProbeStates:
    """Demonstration states to sample at, with what the demonstration did next."""

    obs: dict[str, np.ndarray]  # key -> [S, ...]
    demo_chunks: np.ndarray  # [S, H, D] the demonstrated actions from each state
    phases: list[str]


def probe_states(
    episodes: Sequence[Episode], keys: Sequence[str], horizon: int, num_states: int, seed: int = 0
) -> ProbeStates:
    """`num_states` (episode, step) pairs drawn uniformly among those with a full chunk ahead."""
    pairs = [(e, t) for e, ep in enumerate(episodes) for t in range(len(ep) - horizon + 1)]
    if not pairs:
        raise ValueError(f"no demonstration is at least {horizon} steps long: nothing to probe")
    rng = np.random.default_rng(seed)
    picked = [pairs[i] for i in sorted(rng.choice(len(pairs), min(num_states, len(pairs)), replace=False))]
    obs = {k: np.stack([episodes[e].obs[k][t] for e, t in picked]).astype(np.float32) for k in keys}
    chunks = np.stack([episodes[e].actions[t : t + horizon] for e, t in picked]).astype(np.float32)
    phases = [gripper_phase(torch.as_tensor(c)) for c in chunks]
    return ProbeStates(obs, chunks, phases)


@torch.no_grad()
def entropy_terms(
    policy: FlowPolicy,
    states: ProbeStates,
    num_samples: int = 20,
    flow_steps: int | None = None,
    batch: int = 64,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Per state and chunk step, [S, H] each: AAC's E(t) and its terms, E(t) in raw units, the scale-free
    translation entropy, and the magnitudes of the sampled mean and the demonstrated translation."""
    saved = policy.cfg.num_inference_steps
    if flow_steps is not None:
        policy.cfg.num_inference_steps = int(flow_steps)
    out: dict[str, list[np.ndarray]] = {k: [] for k in (*TERMS, "mean_motion", "demo_motion")}
    try:
        size = len(states.phases)
        for start in range(0, size, batch):
            rows = slice(start, min(start + batch, size))
            obs = {k: v[rows] for k, v in states.obs.items()}
            seeds = [seed * 1_000_003 + i for i in range(rows.start, rows.stop)]
            samples = policy.sample_chunks(obs, num_samples, seeds=seeds)
            diag = aac_diagnostics(samples.normalized, samples.raw)
            raw = aac_diagnostics(samples.raw, samples.raw)
            motion = samples.raw[..., :3].mean(1).norm(dim=-1).double()  # [B, H]
            for name in ("entropy", "entropy_pos", "entropy_rot", "entropy_grip"):
                out[name].append(getattr(diag, name).numpy())
            out["entropy_raw"].append(raw.entropy.numpy())
            out["scale_free_pos"].append((raw.entropy_pos - 3.0 * torch.log(motion + 1e-4)).numpy())
            out["mean_motion"].append(motion.numpy())
            out["demo_motion"].append(np.linalg.norm(states.demo_chunks[rows, :, :3], axis=-1))
    finally:
        policy.cfg.num_inference_steps = saved
    return {k: np.concatenate(v) for k, v in out.items()}


def slope(curve: np.ndarray) -> float:
    """Least-squares slope per step of a mean curve."""
    return float(np.polyfit(np.arange(len(curve)), curve, 1)[0]) if len(curve) > 1 else 0.0


def summarize_terms(terms: Mapping[str, np.ndarray], phases: Sequence[str]) -> list[dict]:
    """Per phase: each term's mean curve over t, its slope and E(H-1) - E(0), and how closely E(t) follows
    log |mean translation| across t (Pearson r of the mean curves)."""
    phases = np.asarray(phases)
    rows = []
    for phase in PHASES:
        mask = np.ones(len(phases), bool) if phase == "all" else phases == phase
        if not mask.any():
            continue
        row: dict = {"phase": phase, "states": int(mask.sum())}
        for name, values in terms.items():
            curve = values[mask].mean(0)
            row[name] = {
                "mean": [round(float(v), 4) for v in curve],
                "slope": slope(curve),
                "change": float(curve[-1] - curve[0]),
            }
        e, m = terms["entropy_pos"][mask].mean(0), np.log(terms["mean_motion"][mask].mean(0) + 1e-4)
        row["r_entropy_pos_log_motion"] = float(np.corrcoef(e, m)[0, 1]) if e.std() and m.std() else 0.0
        rows.append(row)
    return rows


def run_probe(
    checkpoints: Mapping[str, str],
    dataset: str,
    num_states: int = 256,
    num_samples: int = 20,
    flow_steps: Sequence[int] = (4,),
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Every checkpoint at every number of flow steps, on the same demonstration states of `dataset`:
    {states, rows: [{checkpoint, flow_steps, phase, states, <term>: {mean, slope, change}, ...}]}."""
    from tqdm.auto import tqdm

    from vla.data.hdf5 import read_features
    from vla.persist.load import load_any

    policies = {label: load_any(path) for label, path in checkpoints.items()}
    first = next(iter(policies.values()))
    keys = list(first.state_dims)
    episodes = read_features(dataset, keys)
    states = probe_states(episodes, keys, first.horizon, num_states, seed)
    rows = []
    runs = [(label, k) for label in policies for k in flow_steps]
    for label, k in tqdm(runs, desc="entropy probe", disable=not progress):
        terms = entropy_terms(policies[label], states, num_samples, k, seed=seed)
        for row in summarize_terms(terms, states.phases):
            rows.append({"checkpoint": label, "flow_steps": int(k), **row})
    return {
        "dataset": str(dataset),
        "checkpoints": dict(checkpoints),
        "num_samples": num_samples,
        "states": len(states.phases),
        "phases": {p: states.phases.count(p) for p in PHASES[1:]},
        "rows": rows,
    }


def study_jobs(
    root: str | Path,
    task: str,
    experiment: str,
    variants: Mapping[str, Sequence[str]],
    default_dataset: str,
    seed: int = 0,
    python: str | None = None,
) -> list:
    """One training per variant (`vla.scheduler.Job`s, skipped when done, resumed when interrupted): the
    benchmark's recipe plus the variant's overrides; a variant that changes the demonstrations
    (`data.collect.*`) collects its own."""
    import sys

    from vla.scheduler import ROOT, Job

    root, jobs = Path(root), []
    for name, overrides in variants.items():
        out = root / "train" / name
        own_demos = any(o.lstrip("+").startswith("data.collect.") for o in overrides)
        dataset = root / "demos" / f"{name}.hdf5" if own_demos else Path(default_dataset)
        argv = [python or sys.executable, str(ROOT / "scripts" / "train.py"), f"experiment={experiment}"]
        argv += [f"env.task={task}", f"seed={seed}", f"hydra.run.dir={out}", f"data.dataset_path={dataset}"]
        argv += ["data.collect.workers=1", *overrides]
        jobs.append(Job(f"train_{name}", argv, out / "done.json"))
    return jobs
