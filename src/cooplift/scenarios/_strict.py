"""The base of every scenario section: strict keys, finite and bounded numbers."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, field_validator

__all__ = ["MAX_INTEGER", "MAX_MAGNITUDE", "Strict"]


#: Largest magnitude of any number in a scenario or sweep file.  Fields carry their own
#: physical ranges; this bound (far above any physical quantity of a scenario in SI
#: units, and above the 1e12 a weight may use to switch a channel off) keeps every
#: other number from overflowing the arithmetic built on it (1e300 squared is inf).
MAX_MAGNITUDE = 1e15
#: Largest integer (seeds, counts): what NumPy's generators and SQLite hold exactly.
MAX_INTEGER = 2**63 - 1


def _check_magnitude(value: Any) -> Any:
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        if abs(value) > MAX_INTEGER:
            raise ValueError("an integer of magnitude at most 2**63 - 1")
    elif isinstance(value, float):
        if abs(value) > MAX_MAGNITUDE:
            raise ValueError(f"a number of magnitude at most {MAX_MAGNITUDE:g}")
    elif isinstance(value, list | tuple):
        for v in value:
            _check_magnitude(v)
    return value


class Strict(BaseModel):
    """Base of every scenario section: unknown keys, NaN, inf and huge numbers are rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    @field_validator("*", mode="after")
    @classmethod
    def _bounded(cls, value: Any) -> Any:
        return _check_magnitude(value)
