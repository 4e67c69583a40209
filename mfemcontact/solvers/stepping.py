"""Adaptive step-size control: cut back on failure, grow on easy steps, refuse below a minimum."""

from __future__ import annotations

from dataclasses import dataclass


class SteppingError(RuntimeError):
    """The step size fell below its minimum (or too many consecutive cut-backs): says where and why."""


@dataclass
class StepController:
    """Step size h within [h_min, h_max] (units of the controlled variable: s, or a load fraction)."""

    h: float
    h_min: float
    h_max: float
    growth: float = 1.5
    cut: float = 0.5
    easy_iterations: int = 5
    max_cutbacks: int = 12
    cutbacks: int = 0           # consecutive
    total_cutbacks: int = 0

    def accepted(self, iterations: int, floor: bool = False) -> None:
        """A step converged in ``iterations`` Newton iterations: maybe grow the next one.

        ``floor``: the step ended on contact-state cycling below the residual floor
        (``NewtonResult.floor``).  It grows like an easy step: the iterations it took went to a
        few nodes flipping at their stick/slip threshold, which a shorter step does not
        remove (the a_H/74 harder experiment stayed at 0.18 um steps for this reason)."""
        self.cutbacks = 0
        if floor or iterations <= self.easy_iterations:
            self.h = min(self.h * self.growth, self.h_max)

    def rejected(self, where: str, reason: str) -> None:
        """A step failed: cut back, or raise SteppingError naming ``where`` and ``reason``."""
        self.cutbacks += 1
        self.total_cutbacks += 1
        new = self.h * self.cut
        if new < self.h_min * (1.0 - 1e-12) or self.cutbacks > self.max_cutbacks:
            raise SteppingError(
                f"{where}: step {self.h:.3g} failed ({reason}); cutting back would go below the "
                f"minimum {self.h_min:.3g} or exceed {self.max_cutbacks} consecutive cut-backs")
        self.h = new
