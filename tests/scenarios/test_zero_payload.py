"""A zero payload is the limit of light ones, for every built-in scenario with a payload.

For every controller and load-sharing policy of each built-in scenario, runs
at 0 kg, 1e-6 kg and 1e-3 kg are compared state by state.  Where the model is
continuous in the mass the response is linear for such small masses, so the
0 -> 1e-6 kg difference is 1e-6 / (1e-3 - 1e-6) ~ 1.001e-3 times the
1e-6 -> 1e-3 kg one; a branch that treats m = 0 differently (a load split the
controller skips while the plant still makes it) shows as a 0 -> 1e-6 kg jump
as large as the 1e-6 -> 1e-3 kg change or larger.
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.capacity.scenario import controller_names, policy_types, select
from cooplift.errors import ConfigError
from cooplift.scenarios import builtin_names, load_scenario, with_overrides

MASSES = (0.0, 1e-6, 1e-3)
#: linear response: d(0, 1e-6) / d(1e-6, 1e-3) = 1e-6 / (1e-3 - 1e-6); twice that is allowed
#: for the curvature of the response over [0, 1e-3] kg and the integrator's rounding
RATIO = 2.0 * MASSES[1] / (MASSES[2] - MASSES[1])
T_FINAL = 0.3


def _cases():
    out = []
    for name in builtin_names():
        sc = load_scenario(name)
        if not getattr(sc, "payload_kg", 0.0):
            continue
        for ctrl in controller_names(sc):
            for pol in policy_types(sc) or (None,):
                out.append(pytest.param(name, ctrl, pol, id=f"{name}-{ctrl}-{pol or 'own'}"))
    return out


#: the two-arm plant modes and controller policies beyond the DLCC's two policies
DUAL_ARM_MODES = [
    (mode, ctrl, pol)
    for mode, pols in (("sharing", ("independent",)), ("closed", ("independent", "overall")))
    for pol in pols
    for ctrl in ("robust_sdre", "sdre", "miss")
] + [("closed", "sdre", "object")]


@pytest.mark.parametrize(("name", "controller", "policy"), _cases())
def test_zero_payload_is_the_limit_of_light_ones(name, controller, policy):
    _check_limit(select(load_scenario(name), controller, policy))


@pytest.mark.parametrize(("mode", "controller", "policy"), DUAL_ARM_MODES)
def test_zero_payload_is_the_limit_in_every_two_arm_mode(mode, controller, policy):
    over = {"plant.mode": mode, "controller.type": controller, "controller.policy": policy}
    _check_limit(with_overrides(load_scenario("paper-b-cooperative"), over))


#: Kinds that refuse exactly 0 kg (and accept any light payload), with the field and why:
#: the exceptions to the limit, kept visible here.
REFUSES_ZERO = {
    "cable_team": (
        "payload.mass",
        "a massless payload leaves every cable slack: the taut "
        "cable constraint carries no tension and the team cannot lift it",
    ),
}


def _check_limit(base):
    if base.kind in REFUSES_ZERO:
        field, _why = REFUSES_ZERO[base.kind]
        with pytest.raises(ConfigError) as err:
            base.with_payload(0.0).prepare()
        assert err.value.field == field
        for m in MASSES[1:]:
            base.with_payload(m).prepare()  # light payloads are accepted
        return
    refused = []
    for m in MASSES:
        try:
            base.with_payload(m).prepare()
        except ConfigError as err:
            refused.append(err.field)
        else:
            refused.append(None)
    if any(refused):
        # light payloads and no payload are refused alike, by one field (the mission's
        # free payload on its ground: the contact gets infinitely fast as m -> 0)
        assert len(set(refused)) == 1, refused
        return
    # a short run: E_max from t = 0 (the spiral's window from 5 s would check nothing)
    base = with_overrides(base, {"sim.t_final": T_FINAL, "requirements.error_after": 0.0})
    runs = [base.with_payload(m).run() for m in MASSES]
    statuses = {r.status for r in runs}
    assert len(statuses) == 1, statuses
    d01 = float(np.max(np.abs(runs[0].states - runs[1].states)))
    d12 = float(np.max(np.abs(runs[1].states - runs[2].states)))
    assert d01 <= RATIO * d12 + 1e-12, (d01, d12, d01 / d12 if d12 else None)
