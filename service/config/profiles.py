"""``[supervisor] profile``: settings for the computer the service runs on, put under the
configuration's own (a value the file sets wins). What each sets, and the figure that chose it, is
in the README ("Profiles"): this machine's figures and the target's core count; none was measured
on a Pi or a Jetson."""

from __future__ import annotations

from typing import Any

JETSON_PROVIDERS = ["TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"]

PROFILES: dict[str, dict[str, Any]] = {
    # 4 Cortex-A72: the model on three cores, one left to the drivers, fusion and radar; at most
    # 9 frames a second, the thermal camera's rate (a person's temperature needs its frame anyway)
    "pi4": {"workers": {"detect": {"threads": 3, "max_rate_hz": 9.0}}},
    # 4 Cortex-A76 (2-3x a Pi 4's core): 15 frames a second
    "pi5": {"workers": {"detect": {"threads": 3, "max_rate_hz": 15.0}}},
    # the model on the GPU (NVIDIA's onnxruntime-gpu wheel), two CPU threads for what falls back
    "jetson": {"workers": {"detect": {"threads": 2, "providers": JETSON_PROVIDERS}}},
}


def under(defaults: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with ``defaults`` filled in wherever it says nothing (tables merged key by key)."""
    out = dict(defaults)
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = under(out[key], value)
        else:
            out[key] = value
    return out


def with_profile(data: dict[str, Any]) -> dict[str, Any]:
    """The configuration's data with its profile's settings under it (an unknown profile is left
    for validation to name)."""
    sup = data.get("supervisor")
    name = sup.get("profile") if isinstance(sup, dict) else None
    return under(PROFILES[name], data) if isinstance(name, str) and name in PROFILES else data
