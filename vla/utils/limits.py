"""Upper bounds on every count a config can set, checked in the config's constructor, before anything is built.

A checkpoint's or pretrained directory's config is data someone handed over: `num_layers: 10**6` builds a
million modules even on the `meta` device (minutes, gigabytes) before any shape can disagree, and
`num_inference_steps: 10**9` loads fine and then never answers. Each bound is far above what any released
model uses (GR00T N1.5: 16 DiT layers, 32 heads, width 1536, 32 embodiments, 4 inference steps), so it
refuses only what no real policy needs.
"""

from __future__ import annotations

MAX_LAYERS = 128  # transformer / MLP layers of any stack
MAX_HEADS = 256  # attention heads
MAX_WIDTH = 32_768  # hidden widths, encoder widths, output projections
MAX_TOKENS = 8_192  # sequence length, future tokens, text tokens
MAX_EMBODIMENTS = 1_024  # per-embodiment banks
MAX_HORIZON = 1_024  # action steps per chunk
MAX_INFERENCE_STEPS = 1_000  # Euler steps per sample
MAX_SAMPLES = 1_024  # candidate chunks per observation (AAC, BID)
MAX_IMAGE_SIZE = 2_048  # square encoder input, pixels per side
MAX_PROMPT_CHARS = 2_048  # an instruction's length in characters (LIBERO's longest is about 100)


def check_count(owner: str, name: str, value: object, maximum: int, minimum: int = 1) -> None:
    """A whole number in [minimum, maximum], or a ValueError naming `owner.name`, the value and the range."""
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        raise ValueError(
            f"{owner}.{name} must be a whole number in [{minimum}, {maximum}] (vla.utils.limits), got {value!r}"
        )


# normalizer statistics a checkpoint may carry: `fit` sets scales below its eps (1e-6) to 1, so a smaller
# or negative scale, or values beyond these, come from an edited file, and would send actions of 1e38
MIN_NORMALIZER_SCALE = 1e-7
MAX_NORMALIZER_SCALE = 1e6
MAX_NORMALIZER_OFFSET = 1e6
