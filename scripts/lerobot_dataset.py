"""Our robomimic-layout HDF5 demonstrations to and from LeRobotDataset v3.0 folders:

    python scripts/lerobot_dataset.py export data/demos/Lift.hdf5 data/lerobot/Lift [--fps 20]
    python scripts/lerobot_dataset.py import data/lerobot/Lift data/demos/Lift_from_lerobot.hdf5

A LeRobot folder also trains directly: `python scripts/train.py data.dataset_path=data/lerobot/Lift`.
"""

from __future__ import annotations

import argparse
import sys

from vla.data.datamodule import episode_instruction
from vla.data.hdf5 import DatasetError, read_dataset, read_env_args, read_provenance, write_dataset
from vla.data.lerobot_export import export_lerobot
from vla.data.lerobot_import import import_lerobot
from vla.envs.features import recorded_names
from vla.policy import PolicyConfig
from vla.utils.io import OutputExistsError


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    out = sub.add_parser("export", help="HDF5 -> LeRobotDataset v3.0")
    out.add_argument("hdf5")
    out.add_argument("folder")
    out.add_argument("--fps", type=int, default=20)
    out.add_argument("--overwrite", action="store_true", help="replace `folder` when it is a previous export")
    out.add_argument(
        "--state-keys",
        nargs="+",
        default=None,
        help="the keys that form observation.state, in order (default: the policy's default state keys)",
    )
    back = sub.add_parser("import", help="LeRobotDataset v3.0 -> HDF5")
    back.add_argument("folder")
    back.add_argument("hdf5")
    back.add_argument("--overwrite", action="store_true", help="replace `hdf5` when it is a dataset file")
    args = parser.parse_args()
    try:
        run(args)
    except (DatasetError, OutputExistsError) as err:
        sys.exit(f"lerobot_dataset: {err}")


def run(args: argparse.Namespace) -> None:
    if args.command == "export":
        episodes = read_dataset(args.hdf5)
        task = episode_instruction(args.hdf5, episodes[0])
        # the file's raw keys (a dataset keeps robomimic's names); the policy's default features by default
        keys = args.state_keys or recorded_names(PolicyConfig().state_keys)
        missing = [k for k in keys if k not in episodes[0].obs]
        if missing:
            raise DatasetError(
                f"{args.hdf5}: no state key(s) {missing} (it has {sorted(episodes[0].obs)}); choose --state-keys"
            )
        root = export_lerobot(
            episodes,
            args.folder,
            task,
            args.fps,
            state_keys=keys,
            env_args=read_env_args(args.hdf5),
            overwrite=args.overwrite,
            source=read_provenance(args.hdf5),
        )
        print(f"wrote {len(episodes)} episodes to {root}")
    else:
        episodes, env_args = import_lerobot(args.folder)
        write_dataset(args.hdf5, episodes, env_args or {"env_name": ""}, overwrite=args.overwrite)
        print(f"wrote {len(episodes)} episodes to {args.hdf5}")


if __name__ == "__main__":
    main()
