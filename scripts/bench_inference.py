"""ms per replan of the demo's policy against the number of sampled chunks N.

    python scripts/bench_inference.py [--ckpt PATH] [--model flow_mlp] [--samples 1,5,10,20,40]

Without --ckpt the policy is built from the model config with random weights (timing depends on
the architecture, not the weights). With a VL encoder it also times the encoder alone (once per
observation). The last line is JSON: {"device", "samples", "ms_per_replan"[, "encoder_ms"]}.
"""

from __future__ import annotations

import argparse
import json

import torch

from vla.eval.bench import bench_policy, median_ms, replan_ms


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--ckpt", default=None, help="a vla checkpoint; default: build from --model")
    parser.add_argument("--model", default="flow_mlp", help="configs/model/<name>.yaml when no --ckpt")
    parser.add_argument("--samples", default="1,5,10,20,40")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (1 is fastest on a busy 2-core CPU)"
    )
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for the model config")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    samples = [int(n) for n in args.samples.split(",")]
    policy, obs, what = bench_policy(args.model, args.overrides, args.ckpt)
    policy.to(args.device)
    params = sum(p.numel() for p in policy.trainable_parameters())
    ms = replan_ms(policy, obs, samples, args.repeats)
    device = (
        torch.cuda.get_device_name() if args.device.startswith("cuda") else f"cpu ({args.threads} threads)"
    )
    print(
        f"{what}: {params / 1e6:.2f} M trainable parameters, {policy.cfg.num_inference_steps} Euler steps, {device}"
    )
    print(f"{'N':>4} {'ms/replan':>10} {'x N=1':>7}")
    for n, t in zip(samples, ms, strict=True):
        print(f"{n:>4} {t:>10.2f} {t / ms[0]:>7.2f}")
    result = {"device": device, "samples": samples, "ms_per_replan": [round(t, 3) for t in ms]}
    if policy.encoder is not None:  # the frozen encoder runs once per observation, whatever N is
        with torch.no_grad():
            encoder_ms = median_ms(lambda: policy.vl_tokens(obs), args.repeats, sync=args.device != "cpu")
        print(
            f"of which the frozen encoder (once per observation, shared by the N samples): {encoder_ms:.2f} ms"
        )
        result["encoder_ms"] = round(encoder_ms, 3)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
