"""Report building blocks: Markdown tables, a Markdown report, and binomial confidence intervals."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ssap_env.files import atomic_write_text

__all__ = ["Report", "markdown_table", "wilson_interval"]


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    """A GitHub Markdown table; floats get 3 significant digits below 10 and one decimal above."""
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.1f}" if abs(v) >= 10 else f"{v:.3g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a success rate (default 95 %), as fractions in [0, 1].

    Unlike the percentile bootstrap it stays informative at 0 and ``n`` successes
    (0/50 gives [0, 0.071], not [0, 0]).
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"need n >= 1 and 0 <= successes <= n, got successes={successes}, n={n}")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # at the ends the exact bound is 0 or 1; rounding must not put it a hair inside
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


class Report:
    """Collects Markdown sections (printing each as it is added) and writes ``OUT/report.md``."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.parts: list[str] = []

    def add(self, text: str, echo: bool = True) -> None:
        self.parts.append(text)
        if echo:
            print(text + "\n", flush=True)

    def image(self, name: str, caption: str) -> None:
        self.parts.append(f"![{caption}]({name})\n\n*{caption}*")

    def write(self, header: str) -> Path:
        path = self.out / "report.md"
        atomic_write_text(path, header + "\n\n" + "\n\n".join(self.parts) + "\n")
        return path
