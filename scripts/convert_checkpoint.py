"""A Lightning checkpoint as a pretrained directory (config.json, model.safetensors, normalizer.safetensors):

    python scripts/convert_checkpoint.py path/to/last.ckpt path/to/pretrained_dir

The checkpoint is read with weights_only=True (vla.checkpoint); the directory loads with
vla.pretrained.from_pretrained, or wherever a `ckpt_path` is asked for.
"""

from __future__ import annotations

import argparse

from vla.checkpoint import load_policy
from vla.pretrained import save_pretrained


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("ckpt", help="a vla Lightning checkpoint (.ckpt)")
    parser.add_argument("out", help="the pretrained directory to write")
    args = parser.parse_args()
    out = save_pretrained(load_policy(args.ckpt), args.out, extra={"converted_from": str(args.ckpt)})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
