"""Nominal SDRE of several arms: the stacked Riccati design of Paper B Cases 1 and 2."""

from __future__ import annotations

from cooplift.protocols import FloatArray, KernelSpec, Reference

__all__ = ["StackedSDRE"]


class StackedSDRE:
    """Nominal SDRE of several arms (models.md §3) under the independent or overall policy.

    A thin driver of :class:`~cooplift.controllers.robust_sdre.ArmRiccati`:
    ``u = -R^-1 B' P e + u_add`` per arm.
    """

    def __init__(
        self, arms, Q, R, *, compensation=None, policy="overall", dt=1e-3, riccati_hold_steps=0
    ) -> None:
        from cooplift.controllers.miss import MiSS

        # MiSS with zero switching gain is exactly the nominal SDRE law
        self._law = MiSS(
            arms,
            Q,
            R,
            k_sigma=(0.0, 0.0, 0.0),
            compensation=compensation,
            policy=policy,
            dt=dt,
            riccati_hold_steps=riccati_hold_steps,
        )
        self.policy = policy

    @property
    def law(self):
        """The zero-gain :class:`~cooplift.controllers.miss.MiSS` law it drives."""
        return self._law

    @property
    def diagnostics(self):
        return {"riccati_held": self._law.diagnostics["riccati_held"]}

    def gains(self, state: FloatArray) -> list[FloatArray]:
        return self._law.gains(state)

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        return self._law.update(t, state, reference)

    def compiled_reason(self) -> str:
        return self._law.compiled_reason()

    def compiled(self) -> KernelSpec | None:
        """The zero-gain MiSS kernel, logging ``riccati_held`` alone."""
        return self._law.compiled(surface_diagnostics=False)
