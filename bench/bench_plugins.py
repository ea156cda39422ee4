"""Plugin kernels against the built-in laws: a user's compiled controller is not slower.

Times, in this process, the loop (``metadata["loop_seconds"]``, compile time
excluded) of the same ``dual_arm`` run (Paper B's cooperative task, 5 s at 1 kHz)
with the plugin controller of ``examples/plugins/dual_pd.py`` (one kernel over
named records, composed into the compiled loop) and with the built-in robust
SDRE (overall policy); and the loop of the same ``quad_team`` run (Paper A's
spiral, 40 s at 200 Hz, under the gust) with the plugin controller of
``examples/plugins/quad_geometric.py`` (a geometric PD law with frozen gains, one
kernel) and with the built-in decentralised ROSMC.  The target is a plugin loop
within 1.3x of the built-in one.  The plugin laws do less work per step than the
built-in ones (the robust SDRE and ROSMC solve Riccati equations every step; PD
plus gravity and the geometric law have frozen gains), so the ratios bound what
composing a plugin kernel costs, not a comparison of the laws.  Medians of a few
runs after a warm-up, the two loops of a row timed in the same process; the
machine may be shared.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

from _common import Row

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = ROOT / "examples" / "plugins"


def _loop_seconds(sc, repeat: int) -> float:
    sc.run()  # warm: load (or compile) the loop
    return statistics.median(sc.run().metadata["loop_seconds"] for _ in range(repeat))


def run(quick: bool) -> list[Row]:
    """The plugin-versus-built-in rows (``quick``: 1 s runs, 2 repeats)."""
    if str(PLUGINS) not in sys.path:
        sys.path.insert(0, str(PLUGINS))
    from cooplift.scenarios import load_scenario, with_overrides

    over = {
        "sim.t_final": 1.0 if quick else 5.0,
        "sim.engine": "compiled",
        "requirements.error_after": 0.0,
    }
    repeat = 2 if quick else 5
    builtin = with_overrides(load_scenario("paper-b-cooperative"), over)
    plugin = with_overrides(builtin, {"controller.type": "dual_pd:dual_pd"})
    t_builtin = _loop_seconds(builtin, repeat)
    t_plugin = _loop_seconds(plugin, repeat)
    r = t_plugin / t_builtin
    rows = [
        Row(
            "plugins.dual_arm_kernel_loop",
            t_plugin,
            "s",
            "built-in robust SDRE loop",
            t_builtin,
            t_builtin / t_plugin,
            f"plugin/built-in = {r:.2f} (target <= 1.3); {over['sim.t_final']} s at 1 kHz",
        )
    ]
    quad_over = {"sim.t_final": 10.0 if quick else 40.0, "sim.engine": "compiled"}
    rosmc = with_overrides(load_scenario("paper-a-spiral"), quad_over)
    geometric = with_overrides(rosmc, {"controller.type": "quad_geometric:quad_geometric"})
    t_rosmc = _loop_seconds(rosmc, repeat)
    t_geometric = _loop_seconds(geometric, repeat)
    r = t_geometric / t_rosmc
    rows.append(
        Row(
            "plugins.quad_team_kernel_loop",
            t_geometric,
            "s",
            "built-in decentralised ROSMC loop",
            t_rosmc,
            t_rosmc / t_geometric,
            f"plugin/built-in = {r:.2f} (target <= 1.3); {quad_over['sim.t_final']} s at "
            "200 Hz; the geometric law has frozen gains, ROSMC solves a warm Riccati "
            "equation per step: different work",
        )
    )
    return rows


if __name__ == "__main__":
    for row in run("--quick" in sys.argv):
        print(row)
