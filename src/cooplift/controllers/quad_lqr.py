"""Centralised LQR baseline for a rigidly grasped team.

One controller sees the true composite state, uses the SDRE cascade of
:mod:`cooplift.controllers.quad_sdre` with the rotational coefficients frozen
at hover (zero rates, so ``A_r`` is constant and the Riccati equation is solved
once: the LQR at hover) and splits the wrench with the Moore–Penrose
allocation over the whole team.
"""

from __future__ import annotations

from cooplift.controllers.quad_sdre import (
    CascadedSDRELaw,
    DecentralisedTeamController,
    EulerModel,
    SDREWeights,
)
from cooplift.plants.quad_team import TeamParams

__all__ = ["CentralisedLQR", "hover_lqr_law"]


def hover_lqr_law(
    model: EulerModel, weights: SDREWeights | None = None, **kwargs
) -> CascadedSDRELaw:
    """The cascade with constant gains from the linearisation at hover."""
    law = CascadedSDRELaw(model, weights, frozen=True, **kwargs)
    law.name = "lqr"
    return law


class CentralisedLQR(DecentralisedTeamController):
    """Centralised hover-LQR team controller (true state, one law, full split)."""

    def __init__(
        self,
        team: TeamParams,
        weights: SDREWeights | None = None,
        *,
        allocation_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    ) -> None:
        model = EulerModel.from_team(team)
        super().__init__(
            team,
            lambda: hover_lqr_law(model, weights),
            weights=allocation_weights,
            centralised=True,
        )
