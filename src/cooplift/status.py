"""How a run ended: :class:`ExitStatus`, shared by the engine, the requirements and
everything that reads a result (one definition, at the bottom of the layers)."""

from __future__ import annotations

import enum

__all__ = ["ExitStatus"]


class ExitStatus(enum.Enum):
    """How a run ended.  Anything but ``COMPLETED`` marks the result partial."""

    COMPLETED = "completed"
    """The run reached ``t_final``."""
    DIVERGED = "diverged"
    """A state left the divergence bound (``SimSettings.state_bound``), or the task
    output left the workspace of the scenario's requirements (the bounding box
    of the task reference widened by a margin that scales with it)."""
    GROUND_CONTACT = "ground_contact"
    """A flying team went below the ground (``requirements.ground_z``): it crashed."""
    NON_FINITE = "non_finite"
    """A state, input or derivative became NaN or infinite."""
    RICCATI_FAILURE = "riccati_failure"
    """The controller's Riccati equation had no stabilising solution (and the
    controller's fallback, if any, was exhausted)."""
    CONTROLLER_ERROR = "controller_error"
    """The controller raised another cooplift numerical error, or the reference left the
    manipulator's workspace."""
    COMPONENT_ERROR = "component_error"
    """A component (controller, plant, disturbance, trajectory), a user's plugin or a
    built-in, raised an exception other than a cooplift numerical error (``SystemExit``
    included), or returned a value of the wrong type or shape; the message names the
    component, its role and the time, ``metadata["failure"]`` holds the details."""
    INTERRUPTED = "interrupted"
    """The user interrupted the run (Ctrl-C)."""
    PAYLOAD_TIPPED = "payload_tipped"
    """A cable team's cables would tip its resting payload about an edge (no mode of
    the cables and the ground contact is consistent while the payload rests; tipping is
    not modelled, so the run stops there).  The plant's state, not the controller's
    stability, ended the run (``docs/cables.md``)."""
    TASK_FAILED = "task_failed"
    """The scenario's task could not go on (the mission's grasp missed its capture
    radius); the run stops there."""

    @property
    def ok(self) -> bool:
        return self is ExitStatus.COMPLETED
