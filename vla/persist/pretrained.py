"""A policy as a pretrained directory, in the layout LeRobot policies use: what a robot stack or another
framework can read without Lightning, torch's pickle format or this package's classes.

    <dir>/config.json              the policy's config, its data spec, strategy metadata and format version
    <dir>/model.safetensors        its weights (normalizer buffers included; a frozen encoder is rebuilt from
                                   the config, as in a checkpoint)
    <dir>/normalizer.safetensors   the normalizer statistics alone (state/action offset and scale)

The config holds the payload a checkpoint's `vla` entry holds (vla.persist.payload), with its format and
type. Loading parses JSON and safetensors only, never a pickle, and checks the config against the weights'
shapes before building anything, as for a checkpoint (vla.persist.checks). The directory is written under
a temporary name and swapped in, so a reader never sees half of one; an existing directory is replaced only
when it is a previous pretrained directory and the caller passes overwrite=True (vla.utils.io.atomic_dir).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import torch

from vla.persist.checks import restore
from vla.persist.payload import policy_payload
from vla.policy import FlowPolicy
from vla.utils.io import atomic_dir

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
STATS_FILE = "normalizer.safetensors"
FORMAT = "vla.pretrained/1"
NORMALIZERS = ("state_normalizer", "action_normalizer")


class PretrainedError(ValueError):
    """A pretrained directory that is missing a file or does not hold what its config says."""


def normalizer_stats(policy: FlowPolicy) -> dict[str, torch.Tensor]:
    return {
        f"{name}.{stat}": getattr(getattr(policy, name), stat).detach().cpu().contiguous()
        for name in NORMALIZERS
        for stat in ("offset", "scale")
    }


def is_legacy_pretrained(path: Path) -> bool:
    """A pretrained directory written before output markers existed: its config names our format."""
    try:
        return json.loads((path / CONFIG_FILE).read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def save_pretrained(
    policy: FlowPolicy, directory: str | Path, extra: dict | None = None, overwrite: bool = False
) -> Path:
    """Write `policy` to `directory`. An existing directory is replaced only when it is a previous
    pretrained directory and `overwrite` is set, and only once the new one is complete; anything else
    there is refused (OutputExistsError), never deleted."""
    from safetensors.torch import save_file

    with atomic_dir(directory, "pretrained", overwrite, recognise=is_legacy_pretrained) as tmp:
        config = {"format": FORMAT, "type": "vla_flow_policy", **policy_payload(policy), **(extra or {})}
        (tmp / CONFIG_FILE).write_text(json.dumps(config, indent=1, sort_keys=True) + "\n")
        state = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
        save_file(state, str(tmp / WEIGHTS_FILE), metadata={"format": FORMAT})
        save_file(normalizer_stats(policy), str(tmp / STATS_FILE), metadata={"format": FORMAT})
    return Path(directory)


def is_pretrained_dir(path: str | Path) -> bool:
    return Path(path).is_dir() and (Path(path) / CONFIG_FILE).exists()


def read_config(path: Path) -> dict:
    """config.json as a mapping; binary, malformed or non-object content is named, not a traceback."""
    try:
        config = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise PretrainedError(f"{path}: not UTF-8 text (byte {err.start}); expected a JSON object") from None
    except json.JSONDecodeError as err:
        raise PretrainedError(f"{path}: not JSON ({err})") from None
    if not isinstance(config, dict):
        raise PretrainedError(f"{path}: holds a JSON {type(config).__name__}, expected an object")
    return config


def safetensors_shapes(path: Path) -> dict[str, tuple[int, ...]]:
    """Tensor names and shapes from a safetensors header alone (no tensor is read)."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            return {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118
    except (SafetensorError, OSError, ValueError) as err:
        raise PretrainedError(f"{path}: unreadable safetensors ({err})") from None


HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")  # user/repo, as the Hugging Face hub names a repo


def is_hub_id(name: str | Path) -> bool:
    """`user/repo` that is not a local path: where LeRobot falls back to the hub, so do we. A name ending
    in .ckpt is a checkpoint file (one not written yet, such as BID's weak.ckpt), never a repo."""
    return (
        isinstance(name, str)
        and bool(HUB_ID.match(name))
        and not name.endswith(".ckpt")
        and not Path(name).exists()
    )


def resolve_pretrained(
    path_or_id: str | Path, revision: str | None = None, cache_dir: str | Path | None = None
) -> Path:
    """A local pretrained directory, or a hub repo's three files fetched by `hf_hub_download` (from the
    cache only when HF_HUB_OFFLINE is set, as on this machine), pinned to `revision` when given. Only the
    config and the two safetensors files are ever fetched, so no code comes with them."""
    if not is_hub_id(path_or_id):
        return Path(path_or_id)
    from huggingface_hub import constants, hf_hub_download
    from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError

    paths = []
    for name in (CONFIG_FILE, WEIGHTS_FILE, STATS_FILE):
        try:
            paths.append(
                hf_hub_download(
                    str(path_or_id),
                    name,
                    revision=revision,
                    cache_dir=cache_dir,
                    local_files_only=constants.HF_HUB_OFFLINE,
                )
            )
        except (LocalEntryNotFoundError, HfHubHTTPError, OSError, ValueError) as err:
            raise PretrainedError(
                f"{path_or_id}: neither a local directory nor a hub repo with {name} "
                f"(revision {revision or 'main'}; offline: {constants.HF_HUB_OFFLINE}): {err}"
            ) from None
    return Path(paths[0]).parent


def from_pretrained(
    path_or_id: str | Path,
    map_location: str | torch.device = "cpu",
    *,
    revision: str | None = None,
    cache_dir: str | Path | None = None,
) -> FlowPolicy:
    """Rebuild an eval-mode policy from a pretrained directory or hub repo id (no pickle anywhere). The
    config is checked against the weights' shapes before the model is built, and the weights must be
    finite."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    d = resolve_pretrained(path_or_id, revision, cache_dir)
    for name in (CONFIG_FILE, WEIGHTS_FILE, STATS_FILE):
        if not (d / name).is_file():
            raise PretrainedError(
                f"{d}: no {name}; a pretrained directory holds {CONFIG_FILE}, {WEIGHTS_FILE} and {STATS_FILE} "
                "(write one with vla.persist.save_pretrained or scripts/convert_checkpoint.py)"
            )
    config = read_config(d / CONFIG_FILE)
    if config.get("format") != FORMAT:
        raise PretrainedError(f"{d / CONFIG_FILE}: format {config.get('format')!r}, expected {FORMAT!r}")

    def read_weights() -> dict[str, torch.Tensor]:
        try:
            return load_file(str(d / WEIGHTS_FILE), device=str(map_location))
        except (SafetensorError, OSError) as err:
            raise PretrainedError(f"{d}: unreadable safetensors ({err})") from None

    shapes = safetensors_shapes(d / WEIGHTS_FILE)
    policy = restore(
        config, shapes, read_weights, str(d / CONFIG_FILE), PretrainedError, str(d / WEIGHTS_FILE)
    )
    try:
        stats = load_file(str(d / STATS_FILE), device=str(map_location))
    except (SafetensorError, OSError) as err:
        raise PretrainedError(f"{d}: unreadable safetensors ({err})") from None
    for key, value in normalizer_stats(policy).items():
        if key not in stats or not torch.equal(stats[key].to(value.dtype), value):
            raise PretrainedError(f"{d / STATS_FILE}: {key} disagrees with the weights' normalizer")
    return policy
