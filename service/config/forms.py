"""The unified image's forms (``[workers.fusion] unified``): what each names, and its grammar.

A setting of the configuration, so checked with it; service/fusion/unified.py makes the images.
``gray:W`` and ``color:W`` are weighted sums (W 0.1 to 0.9), ``rgbt`` and ``rgbdt`` channel
stacks (``:gray`` for their grayscale), ``rgb``, ``depth`` and ``thermal`` the sensors' own
images, ``none`` no unified image: with weights 0.1 to 0.9 the paper's 26 forms.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Form:
    kind: str  # gray | color | rgbt | rgbdt | rgb | depth | thermal | none
    weight: float = 0.0
    grayscale: bool = False  # the grayscale variant of a stack or of the thermal image

    @property
    def uses_thermal(self) -> bool:
        return self.kind not in ("rgb", "depth", "none")

    def __str__(self) -> str:
        if self.kind in ("gray", "color"):
            return f"{self.kind}:{self.weight:g}"
        return f"{self.kind}:gray" if self.grayscale else self.kind


def parse_form(text: str) -> Form:
    """Parse ``gray:0.3`` and kin; raise ValueError naming the allowed forms."""
    kind, _, weight = text.partition(":")
    if kind in ("gray", "color"):
        try:
            w = float(weight)
        except ValueError:
            raise ValueError(f"unified form {text!r}: weight must be a number 0.1 to 0.9") from None
        if not 0.1 <= w <= 0.9:
            raise ValueError(f"unified form {text!r}: weight must be 0.1 to 0.9")
        return Form(kind, w)
    if kind in ("rgbt", "rgbdt", "thermal") and weight == "gray":
        return Form(kind, grayscale=True)
    if kind in ("rgbt", "rgbdt", "rgb", "depth", "thermal", "none") and not weight:
        return Form(kind)
    raise ValueError(f"unknown unified form {text!r}; use gray:W, color:W (W 0.1-0.9), rgbt, rgbdt, "
                     "rgbt:gray, rgbdt:gray, rgb, depth, thermal, thermal:gray or none")


def all_forms() -> list[Form]:
    """The paper's weighted forms in gray and colour at 0.1 .. 0.9, and the two channel stacks."""
    weights = [round(0.1 * i, 1) for i in range(1, 10)]
    return ([Form("color", w) for w in weights] + [Form("rgbdt"), Form("rgbt")]
            + [Form("gray", w) for w in weights] + [Form("rgbdt", grayscale=True), Form("rgbt", grayscale=True)]
            + [Form("rgb"), Form("depth"), Form("thermal"), Form("thermal", grayscale=True)])
