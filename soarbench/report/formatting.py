"""Text helpers of the report: numbers and intervals as table text, seed ranges, and safe names (file names,
HTML ids) made from untrusted text."""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Iterable, Sequence, Sized

import numpy as np

from soarbench.report import stats as st


def fmt(value: float, digits: int = 1) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text  # no "-0.0"


def fmt_estimate(estimate: st.Estimate | None, digits: int = 1, *, one_seed: bool = False) -> str:
    """"point [low, high]"; "point (1 seed)" where the interval has zero width because only one seed
    was resampled (``one_seed``: one run in every stratum, or one value): that width is no certainty."""
    if estimate is None:
        return "—"
    if estimate.degenerate and (one_seed or estimate.n == 1):
        return f"{fmt(estimate.point, digits)} (1 seed)"
    return f"{fmt(estimate.point, digits)} [{fmt(estimate.low, digits)}, {fmt(estimate.high, digits)}]"


def one_seed_each(strata: Iterable[Sized]) -> bool:
    """True when no stratum (scenario) holds more than one run: the bootstrap has no seeds to resample."""
    return all(len(stratum) <= 1 for stratum in strata)


def fraction(count: int, total: int) -> str:
    return "—" if total == 0 else f"{count}/{total} ({100.0 * count / total:.0f} %)"


def seed_ranges(seeds: Iterable[int]) -> str:
    """0, 1, 2, 5 -> "0–2, 5"."""
    ordered = sorted(set(int(s) for s in seeds))
    parts, start = [], None
    for i, seed in enumerate(ordered):
        if start is None:
            start = seed
        if i + 1 == len(ordered) or ordered[i + 1] != seed + 1:
            parts.append(str(start) if start == seed else f"{start}–{seed}")
            start = None
    return ", ".join(parts) or "—"


_SLUG = re.compile(r"[^a-z0-9]+")


def slug(text: str, limit: int = 40) -> str:
    return _SLUG.sub("-", text.lower()).strip("-")[:limit].strip("-") or "x"


def figure_name(prefix: str, *identity: object) -> str:
    """A safe, unique, stable file name: readable slug + hash of the full (untrusted) identity."""
    digest = hashlib.sha256("\x1f".join(str(part) for part in identity).encode("utf-8")).hexdigest()[:10]
    return f"{prefix}-{slug(str(identity[-1]))}-{digest}.png"


def section_id(prefix: str, text: str) -> str:
    """An HTML id / Markdown anchor from untrusted text: slug plus a short hash (unique, safe)."""
    return f"{prefix}-{slug(text)}-{hashlib.sha256(text.encode('utf-8')).hexdigest()[:8]}"


def mean_n(values: Sequence[float]) -> str:
    return fmt(float(np.mean(values)), 1) + f" (n = {len(values)})" if values else "—"
