"""Precision and recall from match counts: the one definition every scoring uses."""


def precision(tp: int, fp: int) -> float:
    """The share of what was found that is real (0 when nothing was found)."""
    return tp / max(tp + fp, 1)


def recall(tp: int, fn: int) -> float:
    """The share of what is real that was found (0 when nothing is real)."""
    return tp / max(tp + fn, 1)
