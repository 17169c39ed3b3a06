"""Every process has one shape: a step (see step.py) run by the one runner (runner.py), or by
the test node (testnode.py) without Zenoh."""

from service.runtime.step import Answer, Context, Emit, Input, Output, Ports, Step

__all__ = ["Answer", "Context", "Emit", "Input", "Output", "Ports", "Step"]
