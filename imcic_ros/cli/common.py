"""What the commands share: the progress bar."""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["progress"]


def progress(desc: str, enabled: bool, unit: str = "run") -> tuple[Callable[[int, int], None], Callable[[], None]]:
    if not enabled:
        return (lambda i, n: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=0, desc=desc, unit=unit, file=sys.stderr)

    def update(i: int, n: int) -> None:
        # update(), not refresh(): tqdm then redraws at most every 0.1 s (its mininterval),
        # not at every step: a 1,001-frame animation wrote 1,001 bars into a log.
        bar.total = n
        bar.update(i - bar.n)

    return update, bar.close
