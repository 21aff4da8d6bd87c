"""Training throughput: the frozen-feature cache on pixels, or the DiT head's step on LIBERO's shapes.

    python scripts/bench_train.py [--encoder timm_minilm] [--demos 4] [--steps 30]
    python scripts/bench_train.py --libero libero_goal [--model groot_small] [--steps 10]

The first collects (once) a few Lift demos with camera images, then trains the GR00T-style head for a
few steps twice: reading cached encoder features, and encoding frames on the fly. It prints samples/s
of each (after warm-up; the one-off cache build is timed separately) and, last, a JSON line.

With --libero, no env runs: the head of configs/model/<model>.yaml trains on synthetic batches shaped
like that suite's low-dim recipe (its state width, 24 cached MiniLM tokens per instruction, 10
instructions, horizon 16, 7-D actions), one variant at a time, at 1 and 2 threads: before and after
each change (distinct instruction rows, the SDPA backend, torch.compile), then batch sizes. It prints a
Markdown table and, last, a JSON line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import lightning as L
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]


class Throughput(L.Callback):
    def __init__(self, warmup: int) -> None:
        self.warmup, self.samples, self.start = warmup, 0, None

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.warmup:
            self.start = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if self.start is not None:
            self.samples += len(batch["actions"])

    def rate(self) -> float:
        return self.samples / (time.perf_counter() - self.start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--encoder", default="timm_minilm", help="configs/model/encoder/<name>.yaml")
    parser.add_argument("--demos", type=int, default=4)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--image-size", type=int, default=84, help="the cameras' render size")
    parser.add_argument(
        "--encoder-size", type=int, default=None, help="the encoder's input size (default: its config's)"
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--libero", default=None, help="a LIBERO suite: time the head's step on its shapes")
    parser.add_argument("--model", default="groot_small", help="with --libero: configs/model/<name>.yaml")
    args = parser.parse_args()
    if args.libero:
        head_table(args.libero, args.model, args.steps)
        return
    torch.set_num_threads(args.threads)

    from vla.data.collect import CollectConfig, collect_demos
    from vla.data.datamodule import DemoDataModule
    from vla.envs import EnvConfig
    from vla.envs.features import camera_of
    from vla.lit_module import VLALitModule

    encoder = yaml.safe_load((ROOT / "configs/model/encoder" / f"{args.encoder}.yaml").read_text())
    encoder.pop("_target_")
    if args.encoder_size is not None:
        encoder["image_size"] = args.encoder_size
    cameras = [camera_of(k) for k in encoder["camera_keys"]]  # image.wrist -> robot0_eye_in_hand
    dataset = ROOT / "data" / "demos" / f"Lift_{'_'.join(cameras)}_{args.image_size}.hdf5"
    env = EnvConfig(task="Lift", cameras=cameras, image_size=args.image_size)
    collect_demos(CollectConfig(env=env, num_demos=args.demos, out_path=str(dataset)))
    head = yaml.safe_load((ROOT / "configs/model/groot_small.yaml").read_text())["policy"]["head"]
    keys = ["eef_pos", "eef_quat", "gripper_qpos"]
    rates, build_s = {}, None
    with tempfile.TemporaryDirectory() as cache_dir:
        for mode in ("cached", "on_the_fly"):
            dm = DemoDataModule(
                dataset_path=str(dataset),
                obs_keys=keys,
                horizon=16,
                num_demos=args.demos,
                batch_size=args.batch,
                val_fraction=0.0,
                feature_cache_dir=cache_dir if mode == "cached" else None,
            )
            module = VLALitModule(policy={"state_keys": keys, "head": head, "encoder": encoder})
            meter = Throughput(warmup=3)
            trainer = L.Trainer(
                max_steps=args.steps + 3,
                logger=False,
                enable_progress_bar=False,
                enable_checkpointing=False,
                limit_val_batches=0,
                callbacks=[meter],
                default_root_dir=cache_dir,
            )
            start = time.perf_counter()
            trainer.fit(module, datamodule=dm)
            if mode == "cached":
                build_s = time.perf_counter() - start - (args.steps * args.batch) / max(meter.rate(), 1e-9)
            rates[mode] = meter.rate()
    ratio = rates["cached"] / rates["on_the_fly"]
    print(
        f"encoder {args.encoder} at {encoder['image_size']}px, {args.demos} demos rendered at {args.image_size}px, "
        f"batch {args.batch}, {args.threads} threads"
    )
    print(f"cached features: {rates['cached']:.1f} samples/s (cache built once in ~{build_s:.0f} s)")
    print(f"on the fly:      {rates['on_the_fly']:.1f} samples/s")
    print(f"speed-up from the cache: {ratio:.1f}x")
    print(
        json.dumps(
            {
                "encoder": args.encoder,
                "encoder_image_size": encoder["image_size"],
                "device": "cpu",
                "cached_samples_per_s": round(rates["cached"], 2),
                "on_the_fly_samples_per_s": round(rates["on_the_fly"], 2),
                "ratio": round(ratio, 2),
            }
        )
    )


def head_table(suite: str, model: str, steps: int) -> None:
    from vla.envs.libero import suite_layout
    from vla.eval.train_bench import BatchShape, Variant, run_variant

    head = yaml.safe_load((ROOT / "configs/model" / f"{model}.yaml").read_text())["policy"]["head"]
    state_dim = 3 + 3 + 2 + suite_layout(suite).dim  # eef pos, eef axis-angle, gripper, object-state
    head["max_state_dim"] = max(head.get("max_state_dim", 64), state_dim)
    shape = BatchShape(state_dim=state_dim)
    variants = [
        *(
            Variant(f"before: every row through the VL adapter ({n} thr)", n, distinct_rows=False)
            for n in (1, 2)
        ),
        *(Variant(f"distinct instruction rows ({n} thr)", n) for n in (1, 2)),
        *(Variant(f"distinct rows, SDPA math backend ({n} thr)", n, sdpa="math") for n in (1, 2)),
        *(Variant(f"distinct rows, torch.compile ({n} thr)", n, compile=True) for n in (1, 2)),
        *(Variant(f"distinct rows, batch {b} (2 thr)", 2, batch=b) for b in (64, 128, 512)),
    ]
    print(
        f"{model} head on {suite}'s shapes: state {state_dim}, {shape.tokens} tokens x {shape.token_dim}, "
        f"{shape.instructions} instructions, horizon {shape.horizon}; {steps} timed steps after 3"
    )
    print("| variant | batch | steps/s | samples/s | first step (s) |")
    print("|---|---|---|---|---|")
    rows = []
    for variant in variants:
        try:
            timing = run_variant(variant, head, shape, steps)
        except Exception as err:  # a variant this torch or machine cannot run (e.g. no compiler for compile)
            print(f"| {variant.name} | {variant.batch} | failed: {type(err).__name__}: {str(err)[:80]} | | |")
            rows.append({"variant": variant.name, "error": f"{type(err).__name__}: {err}"[:300]})
            continue
        print(
            f"| {variant.name} | {variant.batch} | {timing.steps_per_s:.2f} | {timing.samples_per_s:.0f} "
            f"| {timing.first_step_s:.1f} |",
            flush=True,
        )
        rows.append(
            {
                "variant": variant.name,
                "threads": variant.threads,
                "batch": variant.batch,
                "steps_per_s": round(timing.steps_per_s, 3),
                "samples_per_s": round(timing.samples_per_s, 1),
                "first_step_s": round(timing.first_step_s, 2),
            }
        )
    print(
        json.dumps(
            {"suite": suite, "model": model, "state_dim": state_dim, "torch": torch.__version__, "rows": rows}
        )
    )


if __name__ == "__main__":
    main()
