"""A Lightning checkpoint as a pretrained directory (config.json, model.safetensors, normalizer.safetensors):

    python scripts/convert_checkpoint.py path/to/last.ckpt path/to/pretrained_dir [--overwrite]

The source is read by vla.persist.load_any (a .ckpt with weights_only=True; a pretrained directory or a
hub id, safetensors only, is copied as a fresh directory); the directory loads with
vla.persist.from_pretrained, or wherever a `ckpt_path` is asked for. An existing target is replaced
only when it is a previous pretrained directory and --overwrite is given; anything else is refused.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vla.persist import CheckpointError, PretrainedError, load_any, save_pretrained
from vla.persist.pretrained import is_hub_id, resolve_pretrained
from vla.utils.io import OutputExistsError, content_fingerprint, sha256_of
from vla.utils.trust import RemoteCodeRefused, allow_remote_code


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("ckpt", help="a vla Lightning checkpoint (.ckpt), a pretrained directory or a hub id")
    parser.add_argument("out", help="the pretrained directory to write")
    parser.add_argument(
        "--overwrite", action="store_true", help="replace `out` when it is a previous pretrained directory"
    )
    parser.add_argument(
        "--allow-remote-code",
        action="store_true",
        help="let the encoder's model folder run its own Python (transformers trust_remote_code)",
    )
    args = parser.parse_args()
    allow_remote_code(args.allow_remote_code)
    try:
        policy = load_any(args.ckpt)
        # the file's name and content, not where it lay: a shared folder must not carry a user's paths
        if Path(args.ckpt).is_file():
            source = {"file": Path(args.ckpt).name, "sha256": sha256_of(args.ckpt)}
        else:  # a pretrained directory's files, or a hub repo's as fetched
            name = args.ckpt if is_hub_id(args.ckpt) else Path(args.ckpt).name
            source = {"file": name, "fingerprint": content_fingerprint(resolve_pretrained(args.ckpt))}
        out = save_pretrained(policy, args.out, extra={"converted_from": source}, overwrite=args.overwrite)
    except (CheckpointError, PretrainedError, OutputExistsError, RemoteCodeRefused) as err:
        sys.exit(f"convert_checkpoint: {err}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
