"""Report sentences that judge a claim are chosen from the numbers: every branch."""

from __future__ import annotations

from cooplift_studies.paper_a import (
    _checks,
    rate_feedforward_sentence,
    spiral_cascade_sentence,
    tracking_claim,
)
from cooplift_studies.paper_b import (
    _findings,
    closed_chain_sentence,
    miss_weight_sentence,
    robust_vs_nominal_sentence,
)


def _case(mx, rms, late_max, late_rms, clipped=0.0):
    return {
        "max_position_error_m": mx,
        "rms_position_error_m": rms,
        "max_position_error_after_5s_m": late_max,
        "rms_position_error_after_5s_m": late_rms,
        "rotor_saturated_fraction": clipped,
    }


# ------------------------------------------------------------------ Paper A
def test_tracking_claim_yes_when_better_everywhere_without_more_clipping():
    v, measured = tracking_claim(_case(0.10, 0.02, 0.003, 0.001), _case(0.12, 0.03, 0.004, 0.002))
    assert v == "yes"
    assert "after 5 s: max 3.0 vs 4.0 mm" in measured and "0.0 % vs 0.0 %" in measured


def test_tracking_claim_no_when_worse_over_the_run_and_after_the_transient():
    v, _ = tracking_claim(_case(0.13, 0.04, 0.005, 0.003), _case(0.12, 0.03, 0.004, 0.002))
    assert v == "no"


def test_tracking_claim_is_partial_when_only_the_whole_run_favours_it():
    # the noisy-sensing case of the issue: better whole-run numbers (the velocity step),
    # worse after 5 s (9.0 vs 7.5 mm) and rotors clipped in 43 % of samples against 0 %
    a = _case(0.150, 0.030, 0.0090, 0.0040, clipped=0.43)
    b = _case(0.160, 0.035, 0.0075, 0.0030, clipped=0.0)
    v, measured = tracking_claim(a, b)
    assert v == "partly: holds over the whole run; not after 5 s, without more rotor clipping"
    assert "43.0 % vs 0.0 %" in measured


def test_tracking_claim_counts_clipping_against_an_otherwise_better_case():
    a = _case(0.10, 0.02, 0.003, 0.001, clipped=0.2)
    b = _case(0.12, 0.03, 0.004, 0.002, clipped=0.0)
    assert (
        tracking_claim(a, b)[0]
        == "partly: holds over the whole run, after 5 s; not without more rotor clipping"
    )


def test_paper_a_checks_use_the_computed_verdict():
    c = {
        "spiral_noise": {**_case(0.150, 0.030, 0.0090, 0.0040, 0.43), "status": "completed"},
        "spiral_noise_sdre": {**_case(0.160, 0.035, 0.0075, 0.0030), "status": "completed"},
    }
    (row,) = [r for r in _checks(c) if "noisy" in r["claim"]]
    assert row["verdict"].startswith("partly")


def test_spiral_cascade_sentence_both_branches():
    better = spiral_cascade_sentence(
        _case(0.16, 0.03, 0.0028, 0.001), _case(0.17, 0.03, 0.004, 0.002)
    )
    worse = spiral_cascade_sentence(
        _case(0.16, 0.03, 0.0050, 0.001), _case(0.17, 0.03, 0.004, 0.002)
    )
    assert "treats as a matched disturbance and reduces: after 5 s ROSMC 2.8 mm" in better
    assert "does not reduce here: after 5 s ROSMC 5.0 mm vs SDRE 4.0 mm" in worse


def test_rate_feedforward_sentence_branches():
    sp, sd = _case(0.16, 0.03, 0.0028, 0.001), _case(0.17, 0.03, 0.0040, 0.002)
    rf_good, rs_good = _case(0.15, 0.02, 0.0010, 0.0005), _case(0.16, 0.03, 0.0020, 0.001)
    s = rate_feedforward_sentence(sp, sd, rf_good, rs_good)
    assert s.startswith("Most of the spiral error") and "ROSMC stays ahead" in s
    rf_bad, rs_bad = _case(0.17, 0.04, 0.0050, 0.003), _case(0.16, 0.03, 0.0045, 0.002)
    s = rate_feedforward_sentence(sp, sd, rf_bad, rs_bad)
    assert s.startswith("The zero desired roll/pitch rates of SPEC §3 are not what limits")
    assert "ROSMC does not stay ahead" in s
    rf_mix = _case(0.15, 0.02, 0.0030, 0.003)  # better over the run, worse after 5 s
    s = rate_feedforward_sentence(sp, sd, rf_mix, rs_good)
    assert "ROSMC's lead is partial (holds over the whole run" in s


# ------------------------------------------------------------------ Paper B
def test_robust_vs_nominal_sentence_branches():
    assert "are smaller than" in robust_vs_nominal_sentence((0.004, 0.004), (0.005, 0.005))
    assert "buy accuracy" in robust_vs_nominal_sentence((0.004, 0.004), (0.005, 0.005))
    s = robust_vs_nominal_sentence((0.006, 0.006), (0.005, 0.005))
    assert "are larger than" in s and "cost accuracy" in s
    s = robust_vs_nominal_sentence((0.004, 0.006), (0.005, 0.005))
    assert "neither smaller nor larger on both arms" in s and "consistently" in s


def test_miss_weight_sentence_branches():
    # gap 20 mm (miss 25, robust 5); the same weight brings MiSS to 8 mm: 85 % of the gap
    s = miss_weight_sentence((0.025, 0.02), (0.008, 0.007), (0.005, 0.004))
    assert "most (85%) of the robust-versus-MiSS gap" in s
    s = miss_weight_sentence((0.025, 0.02), (0.022, 0.02), (0.005, 0.004))
    assert "explains only 15% of the robust-versus-MiSS gap" in s
    s = miss_weight_sentence((0.004, 0.003), (0.004, 0.003), (0.005, 0.004))
    assert "no gap to explain" in s


def test_closed_chain_sentence_branches():
    s = closed_chain_sentence((0.05, 0.04), (0.005, 0.005), 0.3)
    assert "the length uncertainty is what hurts" in s and "30%" in s
    s = closed_chain_sentence((0.006, 0.005), (0.005, 0.005), 0.0)
    assert "the length uncertainty adds little" in s


def test_paper_b_findings_are_assembled_from_the_numbers():
    def arms(le, re, sat=0.0):
        return {
            "left": {"max_error_m": le, "saturated_fraction": sat},
            "right": {"max_error_m": re, "saturated_fraction": sat},
        }

    m = {
        "cooperative": arms(0.006, 0.006),
        "cooperative_sdre": arms(0.005, 0.005),
        "cooperative_miss": arms(0.03, 0.03),
        "cooperative_miss_same_weight": arms(0.028, 0.028),
        "cooperative_closed_chain": arms(0.006, 0.006),
        "cooperative_closed_chain_mass_only": arms(0.005, 0.005),
    }
    text = " ".join(_findings(m))
    assert "are larger than" in text and "explains only" in text and "adds little" in text


def test_lqr_high_drag_and_spec_yaw_sentences_branches():
    from cooplift_studies.paper_a import high_drag_sentence, lqr_sentence, spec_yaw_noise_sentence

    sd = {**_case(0.168, 0.02, 0.006, 0.005), "max_body_rate_rad_s": 0.6}
    assert "differ by only 0.20 mm" in lqr_sentence(_case(0.1682, 0.02, 0.006, 0.005), sd)
    s = lqr_sentence(_case(0.175, 0.02, 0.006, 0.005), sd)
    assert "differ by 7.00 mm" in s and "gains matter" in s
    sp = _case(0.16, 0.02, 0.0028, 0.002)
    assert "the gust matters" in high_drag_sentence(_case(0.16, 0.02, 0.031, 0.01), sd, sp)
    assert "hardly changes" in high_drag_sentence(_case(0.16, 0.02, 0.003, 0.002), sd, sp)
    ny = {"max_position_error_m": 0.17, "rotor_saturated_fraction": 0.96}
    nys = {"max_position_error_m": 0.19, "rotor_saturated_fraction": 0.73}
    assert "exceeds the rotors' drag-torque authority" in spec_yaw_noise_sentence(ny, nys)
    calm = {"max_position_error_m": 0.01, "rotor_saturated_fraction": 0.0}
    assert "keep enough drag-torque authority" in spec_yaw_noise_sentence(calm, calm)


def test_paper_b_differences_sentences_follow_the_numbers():
    from cooplift_studies.paper_b import PAPER, _differences

    def arms(le, re):
        return {
            a: {"max_error_m": v, "max_input_norm": 45.0, "saturated_fraction": 0.0}
            for a, v in (("left", le), ("right", re))
        }

    small = PAPER["independent"]["left"]["max_error_m"] / 10
    big = PAPER["independent"]["left"]["max_error_m"] * 10
    m = {
        "independent": arms(small, small),
        "cooperative": arms(0.005, 0.005),
        "cooperative_independent_policy": arms(0.005, 0.005),
    }
    text = "\n".join(_differences(m))
    assert "with smaller errors" in text and "hence the same run" in text
    m = {
        "independent": arms(big, big),
        "cooperative": arms(0.005, 0.005),
        "cooperative_independent_policy": arms(0.006, 0.005),
    }
    text = "\n".join(_differences(m))
    assert "with larger errors" in text and "yet a different run (a defect)" in text
