"""A load capacity with a confidence bound (issue 22, item 4): statistics, search, CLI."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cooplift.capacity.confidence import lower_bound, min_draws, passes_needed, upper_bound
from cooplift.capacity.journal import EvaluationJournal, journal_path
from cooplift.capacity.search import Evaluation, search_capacity
from cooplift.capacity.uncertain import (
    UncertainFeasibility,
    aggregate,
    count_margin,
    missing_draws,
    uncertain_capacity,
)
from cooplift.cli import main
from cooplift.errors import ConfigError
from cooplift.requirements import Margin
from cooplift.scenarios import load_scenario
from cooplift.scenarios.base import draw_seed, with_overrides

GAMMA0 = "uncertainty.gamma0=[0.3,0.1,0.05,0.5,0.3,0.2]"


# ----------------------------------------------------------- Clopper-Pearson
def _tail_at_least(k: int, n: int, p: float) -> float:
    """P(X >= k) for X ~ Binomial(n, p), summed term by term (no scipy)."""
    return math.fsum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(k, n + 1))


def _tail_at_most(k: int, n: int, p: float) -> float:
    return math.fsum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(0, k + 1))


def test_published_two_sided_intervals():
    # the exact 95 % interval (two one-sided 97.5 % bounds): 5 of 10 -> [0.1871, 0.8129],
    # 0 of 10 -> [0, 0.3085] (the tables of Clopper and Pearson's construction)
    assert lower_bound(5, 10, 0.975) == pytest.approx(0.18709, abs=5e-5)
    assert upper_bound(5, 10, 0.975) == pytest.approx(0.81291, abs=5e-5)
    assert lower_bound(0, 10, 0.975) == 0.0
    assert upper_bound(0, 10, 0.975) == pytest.approx(0.30850, abs=5e-5)


@pytest.mark.parametrize("n", [1, 7, 20, 100])
@pytest.mark.parametrize("c", [0.9, 0.95, 0.99])
def test_closed_forms_at_the_ends(n, c):
    # k = n: P^n = 1 - c; k = 1: 1 - (1 - P)^n = 1 - c
    assert lower_bound(n, n, c) == pytest.approx((1 - c) ** (1 / n), rel=1e-10)
    assert lower_bound(1, n, c) == pytest.approx(1 - c ** (1 / n), rel=1e-9)
    assert upper_bound(0, n, c) == pytest.approx(1 - (1 - c) ** (1 / n), rel=1e-10)


@pytest.mark.parametrize(("k", "n"), [(1, 3), (3, 10), (17, 20), (95, 100), (50, 100), (99, 100)])
@pytest.mark.parametrize("c", [0.8, 0.95])
def test_the_bound_solves_the_binomial_tail(k, n, c):
    lo, hi = lower_bound(k, n, c), upper_bound(k, n, c)
    assert _tail_at_least(k, n, lo) == pytest.approx(1 - c, abs=1e-9)
    assert _tail_at_most(k, n, hi) == pytest.approx(1 - c, abs=1e-9)
    # it is the extreme such P: a little less (more) leaves the tail below 1 - c
    assert _tail_at_least(k, n, lo * (1 - 1e-6)) < 1 - c
    assert _tail_at_most(k, n, hi * (1 + 1e-6)) < 1 - c
    assert lo < k / n < hi


@pytest.mark.parametrize("p_true", [0.3, 0.82, 0.9, 0.97])
def test_coverage_is_at_least_the_confidence(p_true):
    # exact, no sampling: P(lower_bound(K) <= p) over K ~ Binomial(n, p) is >= c
    n, c = 30, 0.9
    cover = math.fsum(
        math.comb(n, k) * p_true**k * (1 - p_true) ** (n - k)
        for k in range(n + 1)
        if lower_bound(k, n, c) <= p_true
    )
    assert cover >= c - 1e-12


def test_passes_needed_and_min_draws():
    for n, c, p in [(100, 0.95, 0.9), (20, 0.95, 0.7), (50, 0.99, 0.8), (29, 0.95, 0.9)]:
        k = passes_needed(n, c, p)
        assert k is not None
        assert lower_bound(k, n, c) >= p > lower_bound(k - 1, n, c)
    n = min_draws(0.95, 0.9)
    assert n == 29  # ln(0.05) / ln(0.9) = 28.4
    assert (0.05) ** (1 / n) >= 0.9 > (0.05) ** (1 / (n - 1))
    assert passes_needed(n - 1, 0.95, 0.9) is None
    with pytest.raises(ConfigError):
        lower_bound(3, 2, 0.95)
    with pytest.raises(ConfigError):
        lower_bound(1, 2, 1.0)


# ------------------------------------------------------------- the verdicts
def test_a_mass_stops_once_it_cannot_pass():
    n, k_min = 10, 8  # 2 failures allowed
    draws = {i: Evaluation(1.0, i not in (1, 4, 6)) for i in range(n)}
    ev = aggregate(1.0, draws, n, 0.9, 0.5, k_min)
    assert ev is not None and not ev.feasible
    assert ev.n_run == 7 and ev.stopped_early and ev.passes == 4  # decided by draw 6
    # unknown draws below the deciding failure are still needed; above it they are not
    partial = {i: d for i, d in draws.items() if i != 2}
    assert missing_draws(partial, n, k_min) == [2]
    assert aggregate(1.0, partial, n, 0.9, 0.5, k_min) is None
    ok = {i: Evaluation(1.0, i != 3) for i in range(n)}
    ev = aggregate(1.0, ok, n, 0.9, 0.5, k_min)
    assert ev.feasible and ev.n_run == n and ev.lower == lower_bound(9, 10, 0.9)


# ------------------------------------------- the search on a known curve
class Logistic:
    """A synthetic draw: draw i passes at mass m when u_i < P(m) = 1 / (1 + exp((m - m50) / s)),
    u_i uniform from a seeded generator (the same u_i at every mass, as seeds are)."""

    def __init__(self, n: int, m50: float, s: float, seed: int) -> None:
        self.u = np.random.default_rng(seed).random(n)
        self.m50, self.s = m50, s
        self.calls = 0

    def __call__(self, item: tuple[float, int]) -> bool:
        self.calls += 1
        m, i = item
        return bool(self.u[i] < 1.0 / (1.0 + math.exp((m - self.m50) / self.s)))

    def threshold(self, k_min: int) -> float:
        """The mass above which fewer than k_min draws pass: P(m) = u_(k_min)."""
        u_k = np.sort(self.u)[k_min - 1]
        return self.m50 + self.s * math.log(1.0 / u_k - 1.0)


@pytest.mark.parametrize(
    ("n", "c", "p", "seed"), [(100, 0.95, 0.9, 0), (40, 0.9, 0.8, 3), (200, 0.99, 0.5, 7)]
)
@pytest.mark.parametrize("batch", [1, 3])
def test_the_search_finds_the_mass_where_the_bound_crosses(n, c, p, seed, batch):
    draw = Logistic(n, m50=12.0, s=0.8, seed=seed)
    feas = UncertainFeasibility(draw, n, c, p)
    res = search_capacity(feas, start=3.0, step=3.0, tol=0.01, batch=batch, map_fn=feas.map_masses)
    m_star = draw.threshold(feas.k_min)
    assert res.capacity_kg is not None and res.bounded
    assert res.capacity_kg <= m_star < res.upper_kg
    assert res.upper_kg - res.capacity_kg <= 0.01
    at = next(e for e in res.evaluations if e.mass_kg == res.capacity_kg)
    assert at.lower >= p and at.n_run == n
    above = next(e for e in res.evaluations if e.mass_kg == res.upper_kg)
    assert not above.feasible
    # masses far above the threshold stopped after the allowance of failures
    assert any(e.stopped_early and e.n_run == n - feas.k_min + 1 for e in res.evaluations)
    # in one process only the draws that decide are run
    assert draw.calls == feas.runs == sum(e.n_run for e in res.evaluations)


class LinearMargins:
    """A synthetic draw with a margin: draw i passes at m while m <= m_i (m_i seeded normal),
    its margin falling linearly in the mass, as a motor's torque margin does."""

    def __init__(self, n: int, seed: int) -> None:
        self.th = 10.0 + np.random.default_rng(seed).normal(0.0, 0.8, n)

    def __call__(self, item: tuple[float, int]) -> Evaluation:
        m, i = item
        v = (self.th[i] - m) / 10.0
        return Evaluation(m, v >= 0, (Margin("c", v),))


@pytest.mark.parametrize("guided", [True, False])
def test_guided_refinement_on_the_draws_margins(guided):
    n = 100
    draw = LinearMargins(n, seed=2)
    feas = UncertainFeasibility(draw, n, 0.95, 0.9)
    res = search_capacity(
        feas, start=3.1, step=3.1, tol=0.01, guided=guided, map_fn=feas.map_masses
    )
    m_star = sorted(draw.th, reverse=True)[feas.k_min - 1]  # the k_min-th largest threshold
    assert res.capacity_kg <= m_star < res.upper_kg <= res.capacity_kg + 0.01


def test_the_count_margin_has_the_sign_of_the_verdict():
    rng = np.random.default_rng(4)
    n = 20
    for _ in range(300):
        k_min = int(rng.integers(1, n + 1))
        vals = rng.normal(0.0, 1.0, n)
        run = [Evaluation(1.0, bool(v >= 0), (Margin("c", float(v)),)) for v in vals]
        ev = aggregate(1.0, dict(enumerate(run)), n, 0.9, 0.5, k_min)
        passes = int((vals >= 0).sum())
        assert (count_margin(run, n, k_min) >= 0) == (passes >= k_min)
        assert ev.feasible == (passes >= k_min)
        assert (ev.margins[0].value >= 0) == ev.feasible


def test_known_draws_are_not_run_again():
    draw = Logistic(30, m50=5.0, s=0.5, seed=1)
    seen: dict = {}
    feas = UncertainFeasibility(
        draw, 30, 0.9, 0.8, on_draw=lambda m, i, ev: seen.__setitem__((m, i), ev)
    )
    ref = search_capacity(feas, start=1.0, step=1.0, tol=0.01)
    total = draw.calls
    # a resumed search with the first half of the draws run
    half = dict(list(seen.items())[: total // 2])
    again = Logistic(30, m50=5.0, s=0.5, seed=1)
    feas2 = UncertainFeasibility(again, 30, 0.9, 0.8, known_draws=half)
    res = search_capacity(feas2, start=1.0, step=1.0, tol=0.01, known=feas2.known_evaluations())
    assert res.capacity_kg == ref.capacity_kg
    assert again.calls == total - len(half)


# ---------------------------------------------------------------- the seeds
def test_draw_seeds_are_deterministic_distinct_and_fit():
    seeds = [draw_seed(0, i) for i in range(1000)]
    assert len(set(seeds)) == 1000 and all(0 <= s < 2**63 for s in seeds)
    assert seeds == [draw_seed(0, i) for i in range(1000)]
    assert draw_seed(1, 0) != draw_seed(0, 1)


def test_random_sources_per_kind():
    arm = load_scenario("single-arm-line")
    assert arm.random_sources() == ()
    unc = with_overrides(arm, {"uncertainty.gamma0": [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]})
    assert unc.random_sources() == ("uncertainty.gamma0",)
    a, b = unc.with_draw(0), unc.with_draw(1)
    assert a.seed != b.seed and a.prepare().metadata["gamma"] != b.prepare().metadata["gamma"]
    own = with_overrides(unc, {"uncertainty.seed": 5})  # its own seed is derived too
    assert own.with_draw(0).uncertainty.seed != own.with_draw(1).uncertainty.seed
    assert load_scenario("paper-b-cooperative").random_sources() == ("uncertainty.gamma0",)
    team = load_scenario("paper-a-point-to-point")
    assert "uncertainty" in team.random_sources()
    calm = with_overrides(
        team, {"uncertainty.drag": 0.0, "uncertainty.mass": 0.0, "uncertainty.inertia": 0.0}
    )
    assert calm.random_sources() == ()
    assert with_overrides(calm, {"wind.turbulence": True}).random_sources() == ("wind",)


# --------------------------------------------------------------------- CLI
ARGS = [
    "single-arm-line",
    "--set",
    GAMMA0,
    "--set",
    "sim.t_final=0.3",
    "--uncertain",
    "12",
    "--confidence",
    "0.9",
    "--pass-probability",
    "0.6",
    "--step",
    "6",
    "--tol",
    "0.5",
    "-q",
]


def _bytes(out: Path) -> tuple[bytes, bytes]:
    return (out / "dlcc.json").read_bytes(), (out / "dlcc_details.json").read_bytes()


def test_cli_end_to_end(tmp_path):
    out = tmp_path / "a"
    assert main(["dlcc", *ARGS, "--workers", "1", "--out", str(out)]) == 0
    (per,) = json.loads((out / "dlcc.json").read_text()).values()
    (s,) = per.values()
    assert s["draws"] == 12 and s["confidence"] == 0.9 and s["pass_probability"] == 0.6
    assert s["capacity_kg"] is not None and s["lower_bound_at_capacity"] >= 0.6
    assert s["lower_bound_above"] < 0.6
    assert sum(s["binding_counts"].values()) >= 1 and s["binding_constraint"] in s["binding_counts"]
    (d,) = json.loads((out / "dlcc_details.json").read_text())["sdre"].values()
    at = next(e for e in d["evaluations"] if e["mass_kg"] == s["capacity_kg"])
    assert at["draws_run"] == 12 and at["lower_bound"] == lower_bound(at["passes"], 12, 0.9)
    assert d["passes_needed"] == passes_needed(12, 0.9, 0.6)
    assert (out / "pass_probability_sdre_single.png").stat().st_size > 0
    assert not journal_path(out).exists()
    # same seed -> same bytes
    out2 = tmp_path / "b"
    assert main(["dlcc", *ARGS, "--workers", "1", "--out", str(out2)]) == 0
    assert _bytes(out) == _bytes(out2)


def test_workers_give_the_same_bytes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["dlcc", *ARGS, "--no-plots", "--workers", "1", "--out", str(a)]) == 0
    assert main(["dlcc", *ARGS, "--no-plots", "--workers", "2", "--out", str(b)]) == 0
    assert _bytes(a) == _bytes(b)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["single-arm-line", "--uncertain", "50"], "--uncertain"),  # no uncertainty on
        (["single-arm-line", "--set", GAMMA0, "--uncertain", "10"], "--uncertain"),  # N < 29
        (["single-arm-line", "--set", GAMMA0, "--uncertain", "0"], "--uncertain"),
        (["single-arm-line", "--set", GAMMA0, "--uncertain", "10000000"], "--uncertain"),
        (
            ["single-arm-line", "--set", GAMMA0, "--uncertain", "50", "--confidence", "1"],
            "--confidence",
        ),
        (
            ["single-arm-line", "--set", GAMMA0, "--uncertain", "50", "--pass-probability", "0"],
            "--pass-probability",
        ),
        (["single-arm-line", "--confidence", "0.9"], "--confidence"),
        (["single-arm-line", "--set", GAMMA0, "--uncertain", "50", "--compare"], "--compare"),
    ],
)
def test_bad_options_are_one_line(tmp_path, capsys, args, field):
    out = tmp_path / "o"
    assert main(["dlcc", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert field in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and not journal_path(out).exists()


def _default_sigint() -> None:
    """In the child: SIGINT back to its default (a background shell starts jobs ignoring it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _draw_lines(path: Path) -> int:
    try:
        return sum(1 for line in path.read_text().splitlines() if '"draw"' in line)
    except OSError:
        return 0


def test_sigint_then_resume_gives_the_same_bytes(tmp_path):
    args = [*ARGS[:-1], "--no-plots", "--workers", "1"]
    args[args.index("sim.t_final=0.3")] = "sim.t_final=0.6"
    ref = tmp_path / "ref"
    assert main(["dlcc", *args, "-q", "--out", str(ref)]) == 0
    out = tmp_path / "cut"
    jpath = journal_path(out)
    proc = subprocess.Popen(
        [sys.executable, "-m", "cooplift", "dlcc", *args, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    deadline = time.time() + 180
    while _draw_lines(jpath) < 20:
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and not out.exists()
    kept = EvaluationJournal(jpath, resume=True)
    n_kept = kept.n_draws
    kept.close()
    assert n_kept >= 20
    res = subprocess.run(
        [sys.executable, "-m", "cooplift", "dlcc", *args, "--out", str(out), "--resume"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert _bytes(out) == _bytes(ref)
    assert not jpath.exists()
    # the resumed search ran only the draws the journal did not hold
    (d,) = json.loads((ref / "dlcc_details.json").read_text())["sdre"].values()
    total = sum(e["draws_run"] for e in d["evaluations"])
    assert n_kept < total
    (row,) = [ln for ln in res.stdout.splitlines() if ln.startswith("│ sdre")]
    runs = int(row.split("│")[-3])  # the table's "runs" column (then "time")
    assert runs == total - n_kept


def test_python_api_resume_runs_nothing_twice():
    sc = with_overrides(
        load_scenario("single-arm-line"),
        {"uncertainty.gamma0": [0.3, 0.1, 0.05, 0.5, 0.3, 0.2], "sim.t_final": 0.3},
    )
    got: dict = {}
    kw = dict(draws=12, confidence=0.9, pass_probability=0.6, step=6.0, tol=0.5, workers=1)
    ref = uncertain_capacity(sc, on_draw=lambda m, i, ev: got.__setitem__((m, i), ev), **kw)
    again = uncertain_capacity(sc, known_draws=got, **kw)
    assert again.runs == 0 and again.to_dict() == ref.to_dict()
    assert ref.runs == len(got)
    # no workers given and no executor_for: in this process (its draws batched on every
    # core's thread, so a decided mass may have run a few draws it did not need), the same result
    auto = uncertain_capacity(sc, **{**kw, "workers": None})
    assert auto.to_dict() == ref.to_dict() and auto.runs >= ref.runs


def test_dask_threads_give_the_same_result():
    pytest.importorskip("distributed")
    from cooplift.sweeps.executors import DaskExecutor

    sc = with_overrides(
        load_scenario("single-arm-line"),
        {"uncertainty.gamma0": [0.3, 0.1, 0.05, 0.5, 0.3, 0.2], "sim.t_final": 0.3},
    )
    kw = dict(draws=12, confidence=0.9, pass_probability=0.6, step=6.0, tol=0.5)
    ref = uncertain_capacity(sc, workers=1, **kw)
    with DaskExecutor(None, workers=1, processes=False) as ex:
        got = uncertain_capacity(sc, executor=ex, **kw)
    assert got.to_dict() == ref.to_dict()


def test_cli_dask_local_gives_the_same_bytes(tmp_path):
    pytest.importorskip("distributed")
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["dlcc", *ARGS, "--no-plots", "--workers", "1", "--out", str(a)]) == 0
    assert (
        main(["dlcc", *ARGS, "--no-plots", "--dask-local", "--workers", "1", "--out", str(b)]) == 0
    )
    assert _bytes(a) == _bytes(b)
