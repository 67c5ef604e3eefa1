"""Progress bars (tqdm) for every step that takes more than a couple of seconds: the demo's
stages, the studies, each Monte Carlo run, the frames of an animation.

Bars go to stderr and only to a terminal: in CI logs, pipes and files nothing is printed, and
``quiet(True)`` (the CLI's ``--quiet``) turns them off everywhere. Library code calls ``bar``;
nothing here decides what is printed on stdout.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

T = TypeVar("T")

_quiet = False


def quiet(value: bool = True) -> None:
    """Turn every progress bar off (``True``) or back to "on a terminal" (``False``)."""
    global _quiet
    _quiet = bool(value)


def enabled() -> bool:
    """Bars are drawn: not quiet, and stderr is a terminal."""
    return not _quiet and bool(getattr(sys.stderr, "isatty", lambda: False)())


class _Off:
    """What ``bar`` yields when bars are off: the same methods, doing nothing."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, s: str = "") -> None:
        pass

    def set_description_str(self, s: str = "") -> None:
        pass


@contextmanager
def bar(total: int | None, desc: str, unit: str = "run") -> Iterator[Any]:
    """A progress bar of ``total`` steps on stderr (``update()`` per step), or an object with
    the same methods that prints nothing when bars are off."""
    if not enabled():
        yield _Off()
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
              dynamic_ncols=True) as b:
        yield b


def track(items: Iterable[T], desc: str, total: int | None = None,
          unit: str = "run") -> Iterator[T]:
    """``items``, advancing a bar as each is taken (``total`` defaults to ``len(items)``)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with bar(total, desc, unit) as b:
        for item in items:
            yield item
            b.update()
