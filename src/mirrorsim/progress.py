"""Progress bars for long work (rich), quiet when not on a terminal or when asked."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

T = TypeVar("T")

__all__ = ["quiet", "track", "progress_enabled"]


def progress_enabled() -> bool:
    """Bars are drawn on an interactive stderr unless ``MIRRORSIM_PROGRESS=0``."""
    flag = os.environ.get("MIRRORSIM_PROGRESS")
    if flag is not None:
        return flag not in ("0", "false", "no", "")
    return sys.stderr.isatty()


@contextmanager
def quiet() -> Iterator[None]:
    """No bars inside the block (work nested in another bar's loop: rich draws one live
    display at a time); the caller's setting is back afterwards."""
    before = os.environ.get("MIRRORSIM_PROGRESS")
    os.environ["MIRRORSIM_PROGRESS"] = "0"
    try:
        yield
    finally:
        if before is None:
            del os.environ["MIRRORSIM_PROGRESS"]
        else:
            os.environ["MIRRORSIM_PROGRESS"] = before


def track(iterable: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """Iterate with a rich progress bar on stderr (a plain iterator when bars are off)."""
    if not progress_enabled():
        yield from iterable
        return
    if total is None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = None
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, transient=True) as bar:
        task = bar.add_task(description, total=total)
        for item in iterable:
            yield item
            bar.advance(task)
