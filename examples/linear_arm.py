"""Poles and a Bode plot of the single arm with python-control (docs/linear.md).

Run ``python examples/linear_arm.py`` to regenerate ``docs/img/linear-arm-bode.png``
and the pole table between the markers in ``docs/linear.md``;
``tests/docs/test_linear_page.py`` checks that the page holds what this script computes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import cooplift
from cooplift.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "linear.md"
FIGURE = ROOT / "docs" / "img" / "linear-arm-bode.png"
BEGIN, END = "<!-- poles:begin -->", "<!-- poles:end -->"


def systems():
    """The arm of ``single-arm-line`` at rest at the path's start, open and closed loop."""
    sc = load_scenario("single-arm-line")
    prep = sc.prepare()
    plant = prep.plant
    x = np.concatenate([prep.x0[:3], np.zeros(3)])
    u = plant.arm.gravity(x[:3])  # holding torque: an equilibrium
    open_loop = cooplift.linearize(plant, x, u, name="arm")
    sdc = cooplift.sdc_statespace(plant, x, name="arm_sdc")
    closed = cooplift.closed_loop_statespace(sc, t=0.0)
    return open_loop, sdc, closed


def pole_table() -> str:
    rows = ["| model | poles [1/s] |", "| --- | --- |"]
    for label, lti in zip(
        (
            "linearisation at rest (`linearize`)",
            "SDC form (`sdc_statespace`)",
            "closed loop, SDRE (`closed_loop_statespace`)",
        ),
        systems(),
    ):
        # finite-difference noise (~1e-12) is not a digit worth printing
        p = [complex(0.0 if abs(z.real) < 1e-6 else z.real, z.imag) for z in lti.poles()]
        p = sorted(p, key=lambda z: (round(z.real, 6), z.imag))
        txt = ", ".join(
            f"{z.real:.4g}" if abs(z.imag) < 1e-9 else f"{z.real:.4g}{z.imag:+.4g}j" for z in p
        )
        rows.append(f"| {label} | {txt} |")
    return "\n".join(rows)


def bode_figure(path: Path) -> Path:
    import control
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    open_loop, _, closed = systems()
    omega = np.logspace(-1, 3, 300)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for lti, style, tag in ((open_loop, "-", "open loop"), (closed, "--", "closed loop (SDRE)")):
        for j, (out, inp) in enumerate(((0, 0), (2, 2))):
            resp = control.frequency_response(lti[out, inp], omega)
            mag = np.abs(np.squeeze(resp.complex))
            ph = np.unwrap(np.angle(np.squeeze(resp.complex))) * 180 / np.pi
            lab = f"{tag}: {lti.output_labels[out]}/{lti.input_labels[inp]}"
            axes[0].loglog(omega, mag, style, color=f"C{j}", label=lab)
            axes[1].semilogx(omega, ph, style, color=f"C{j}")
    axes[0].set_ylabel("|G| [rad/(N m)]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("frequency [rad/s]")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("single arm at the start of single-arm-line: torque to joint angle")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def render(doc: str) -> str:
    head, _, rest = doc.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return f"{head}{BEGIN}\n{pole_table()}\n{END}{tail}"


def main(argv: list[str]) -> int:
    DOC.write_text(render(DOC.read_text()))
    bode_figure(FIGURE)
    print(f"wrote {DOC} and {FIGURE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
