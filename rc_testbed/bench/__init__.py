"""Benchmarks: every module here defining `run(quick: bool) -> list[Figure]` adds figures.

Benchmarks measure; they are not tests. Each module compares against a baseline
measured in the same run where one exists (these machines are shared and noisy).
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterator
from dataclasses import asdict, dataclass

from rc_testbed import interrupts


@dataclass(frozen=True)
class Figure:
    """One measured number: `name` is dotted (area.what), `unit` is SI or a rate."""

    name: str
    value: float
    unit: str
    note: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def areas() -> list[str]:
    """Names of the benchmark modules, in run order."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def run_areas(only: list[str] | None = None, quick: bool = False, progress=None) -> Iterator[list[Figure]]:
    """Run the benchmark modules (all, or those named in `only`), yielding each one's figures as it
    ends: a caller interrupted later still holds the finished areas'. A Ctrl-C that a destructor
    swallowed stops the run after the area it arrived in."""
    known = areas()
    selected = known if not only else only
    unknown = [name for name in selected if name not in known]
    if unknown:
        raise ValueError(f"unknown benchmark area(s) {unknown}; choose from {known}")
    for name in selected:
        if progress:
            progress(name)
        module = importlib.import_module(f"{__name__}.{name}")
        yield module.run(quick=quick)
        interrupts.raise_if_requested()


def format_table(figures: list[Figure]) -> str:
    width = max([len(f.name) for f in figures] + [6])
    lines = [f"{'figure':<{width}}  {'value':>12}  unit          note", "-" * (width + 40)]
    for f in figures:
        lines.append(f"{f.name:<{width}}  {f.value:>12.4g}  {f.unit:<12}  {f.note}")
    return "\n".join(lines)
