"""Which environment seeds a design choice may be made on: the closed-loop validation block.

Choosing the shipped default is a design choice, so it is made on validation environments only
(docs/ood.md, "The rule"). The seeds in use elsewhere are reserved:

- 0-999,999: training and validation environments of the models (seeds 0-339 of
  tools/reproduce_models.sh, the 2D floor plans' 0-239, 100,000+ and 200,000+), kept whole;
- 1,000,000-1,999,999: test environments, never used for a design choice (ctramp-nav-eval's
  seeds, the offline test split data/dataset_test, the held-out suite's sets at 1,100,000+);
- 2,000,000-2,000,039: the 60 s set the fill rule was calibrated on;
- 3,000,000-3,999,999: the randomised training worlds (train_mix.yaml, tools/reproduce_models.sh).

The closed-loop validation block is 5,000,000-5,999,999: generated worlds no model was trained,
calibrated or tested on. ctramp-select-default refuses any range that leaves it.
"""
from __future__ import annotations

RESERVED: tuple[tuple[int, int, str], ...] = (   # [first, end) and what uses them
    (0, 1_000_000, "training and validation environments of the models"),
    (1_000_000, 2_000_000, "test environments (ctramp-nav-eval's, the offline test split and the held-out suite)"),
    (2_000_000, 2_000_040, "the calibration set of the fill rule (60 s environments)"),
    (3_000_000, 4_000_000, "the randomised training worlds (train_mix.yaml)"),
)
VALIDATION_BLOCK = (5_000_000, 6_000_000)


def _range(first: int, end: int) -> str:
    return f"{first:,}-{end - 1:,}"


def validation_seeds_problem(seed0: int, envs: int) -> str:
    """'' when seeds seed0 .. seed0 + envs - 1 all lie in VALIDATION_BLOCK, else why not (naming the
    reserved range they overlap)."""
    first, end = seed0, seed0 + max(envs, 1)
    for lo, hi, what in RESERVED:
        if first < hi and lo < end:
            return (f"seeds {_range(first, end)} overlap {_range(lo, hi)}, {what}: the default is chosen on "
                    f"validation environments only, seeds {_range(*VALIDATION_BLOCK)} (--val-seed0)")
    lo, hi = VALIDATION_BLOCK
    if not (lo <= first and end <= hi):
        return f"seeds {_range(first, end)} leave the validation block {_range(lo, hi)} (--val-seed0, --envs)"
    return ""
