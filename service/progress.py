"""Progress of long work (evaluations over seeds, images, forms) on stderr, where stdout carries
the results (``--json``); shown on a terminal only, so logs and CI output stay plain."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress(items: Iterable[T], what: str, total: int | None = None) -> Iterator[T]:
    width = shutil.get_terminal_size((80, 24)).columns  # a terminal that reports no size: 80
    yield from tqdm(items, desc=what, total=total, file=sys.stderr, disable=None, leave=False, ncols=width)
