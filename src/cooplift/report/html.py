"""One self-contained ``report.html`` for a run or a reproduced paper.

The page holds the metrics table (from ``metrics.json``), every figure of the
directory (PNG and GIF, embedded as base64), and an interactive replay of the
run (play, pause, scrub, orbit, zoom) drawn on a canvas by
``assets/replay.js``, which ships inside the package and is inlined into the
page: the report opens offline, from a file, with nothing fetched.

``cooplift report DIR`` writes it for a run directory (``cooplift run``);
``cooplift reproduce`` writes it beside ``report.md``.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from cooplift.errors import ConfigError
from cooplift.sim.result import write_json_atomic

__all__ = ["render_report", "replay_script", "write_report"]

REPORT_FILE = "report.html"
REPLAY_FILE = "replay.json"
_FIGURES = (".png", ".gif")
_CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1040px;
       color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.status-bad { color: #b00020; font-weight: bold; }
.status-ok { color: #18794e; font-weight: bold; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.85em; color: #555; }
#replay { border: 1px solid #ddd; padding: 0.5em; }
#replay canvas { display: block; width: 100%; cursor: grab; touch-action: none; }
#replay .controls { display: flex; gap: 0.6em; align-items: center; margin-top: 0.4em; }
#replay-slider { flex: 1; }
.note { color: #555; font-size: 0.9em; }
"""


def replay_script() -> str:
    """The replay's JavaScript (``cooplift/report/assets/replay.js``)."""
    return resources.files("cooplift.report").joinpath("assets/replay.js").read_text("utf-8")


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.6g}"
    if v is None:
        return "-"
    return str(v)


def _cell(v: Any) -> str:
    cls = ' class="num"' if isinstance(v, int | float) and not isinstance(v, bool) else ""
    return f"<td{cls}>{html.escape(_fmt(v))}</td>"


def _table(obj: Any, depth: int = 0) -> str:
    """A nested mapping as nested tables; a list of flat mappings as one table."""
    if isinstance(obj, Mapping):
        if not obj:
            return "<em>none</em>"
        rows = []
        for k, v in obj.items():
            inner = _table(v, depth + 1) if isinstance(v, Mapping | list) else None
            value = inner if inner is not None else html.escape(_fmt(v))
            cls = ""
            if k in ("status", "verdict"):
                good = v == ("completed" if k == "status" else "pass")
                cls = ' class="status-ok"' if good else ' class="status-bad"'
            rows.append(f"<tr><th>{html.escape(str(k))}</th><td{cls}>{value}</td></tr>")
        return "<table>" + "".join(rows) + "</table>"
    if isinstance(obj, list):
        if obj and all(isinstance(r, Mapping) for r in obj):
            keys: list[str] = []
            for r in obj:
                keys += [k for k in r if k not in keys]
            head = "".join(f"<th>{html.escape(str(k))}</th>" for k in keys)
            body = "".join("<tr>" + "".join(_cell(r.get(k)) for k in keys) + "</tr>" for r in obj)
            return f"<table><tr>{head}</tr>{body}</table>"
        if len(obj) > 12:
            return html.escape(", ".join(_fmt(v) for v in obj[:12]) + f", ... ({len(obj)} values)")
        return html.escape(", ".join(_fmt(v) for v in obj))
    return html.escape(_fmt(obj))


def _group_table(groups: Mapping[str, Mapping[str, Any]]) -> str:
    cols = [("max_error_m", "max error [mm]", 1e3), ("rms_error_m", "RMS error [mm]", 1e3),
            ("max_input_norm", "max input norm", 1.0),
            ("saturated_fraction", "saturated [%]", 100.0)]  # fmt: skip
    head = "<tr><th>group</th>" + "".join(f"<th>{c[1]}</th>" for c in cols) + "</tr>"
    rows = []
    for name, g in groups.items():
        cells = []
        for key, _, scale in cols:
            v = g.get(key)
            cells.append(_cell(None if v is None else float(v) * scale))
        rows.append(f"<tr><th>{html.escape(name)}</th>{''.join(cells)}</tr>")
    return f"<table>{head}{''.join(rows)}</table>"


def _figures(directory: Path) -> list[tuple[str, str]]:
    out = []
    for p in sorted(directory.iterdir()):
        if p.suffix.lower() in _FIGURES and p.is_file() and not p.name.startswith("."):
            mime = "image/png" if p.suffix.lower() == ".png" else "image/gif"
            data = base64.b64encode(p.read_bytes()).decode("ascii")
            out.append((p.name, f"data:{mime};base64,{data}"))
    return out


def _json_script(data: Any) -> str:
    # JSON inside <script>: keep "</" from closing the element
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def render_report(
    metrics: Mapping[str, Any],
    figures: Sequence[tuple[str, str]],
    replay: Mapping[str, Any] | None,
    *,
    title: str,
    replay_note: str = "",
) -> str:
    """The HTML text of a report (see :func:`write_report`)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    status = metrics.get("status")
    if status is not None:
        ok = status == "completed"
        msg = metrics.get("message") or ""
        parts.append(
            f'<p>Run status: <span class="{"status-ok" if ok else "status-bad"}">'
            f"{html.escape(str(status))}</span> {html.escape(str(msg))}</p>"
        )
    verdict = metrics.get("verdict")
    if verdict is not None:  # a completed run can still fail its requirements
        reasons = "; ".join(str(r) for r in metrics.get("verdict_reasons") or ())
        parts.append(
            f'<p>Verdict: <span class="{"status-ok" if verdict == "pass" else "status-bad"}">'
            f"{html.escape(str(verdict))}</span> {html.escape(reasons)}</p>"
        )
    parts.append("<h2>Replay</h2>")
    if replay is not None:
        parts.append(
            '<div id="replay"><canvas id="replay-canvas" width="800" height="500" '
            'aria-label="replay of the run"></canvas>'
            '<div class="controls"><button id="replay-play" type="button">Play</button>'
            '<input id="replay-slider" type="range" min="0" max="0" value="0" step="1" '
            'aria-label="time">'
            '<span id="replay-time">0.00 s</span>'
            '<button id="replay-reset" type="button">Reset view</button></div>'
            '<p class="note">Drag to orbit, wheel to zoom, space to play or pause.</p></div>'
        )
        parts.append(
            f'<script type="application/json" id="replay-data">{_json_script(replay)}</script>'
        )
    else:
        parts.append(f'<p class="note">No replay: {html.escape(replay_note)}</p>')
    parts.append("<h2>Metrics</h2>")
    groups = metrics.get("groups")
    if isinstance(groups, Mapping) and groups:
        parts.append(_group_table(groups))
    parts.append(_table({k: v for k, v in metrics.items() if k != "groups"}))
    parts.append("<h2>Figures</h2>")
    if not figures:
        parts.append('<p class="note">No figures in this directory.</p>')
    for name, uri in figures:
        parts.append(
            f'<figure><img src="{uri}" alt="{html.escape(name)}">'
            f"<figcaption>{html.escape(name)}</figcaption></figure>"
        )
    if replay is not None:
        parts.append(f"<script>{replay_script()}</script>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _scenario_of(directory: Path, metadata: Mapping[str, Any]):
    from cooplift.scenarios import load_scenario
    from cooplift.scenarios.base import builtin_names, parse_scenario, read_toml

    path = directory / "scenario.toml"
    if path.is_file():
        return parse_scenario(read_toml(path, what=str(path)))
    name = metadata.get("scenario")
    if isinstance(name, str) and name in builtin_names():
        return load_scenario(name)
    return None


def _run_replay(directory: Path, metrics: Mapping[str, Any], frames: int):
    """The replay scene of a run directory, or ``(None, why not)``."""
    from cooplift.report.animate import scene
    from cooplift.sim.load import load_result

    if not any((directory / f).is_file() for f in ("timeseries.csv", "timeseries.npz")):
        return None, "the run was saved without a time series (--timeseries none)"
    sc = _scenario_of(directory, metrics.get("metadata") or {})
    if sc is None:
        return None, "the scenario of this run is unknown (no scenario.toml)"
    try:
        res = load_result(directory)
        return scene(res, sc, frames=frames).to_dict(), ""
    except ConfigError as err:  # e.g. a kind without a drawing: the rest of the report stands
        return None, str(err)


def write_report(
    directory: str | os.PathLike[str],
    *,
    replay=None,
    title: str | None = None,
    frames: int = 240,
) -> Path:
    """Write ``directory/report.html`` and return its path.

    Parameters
    ----------
    directory
        A run directory (``cooplift run``: ``metrics.json``, the time series,
        ``scenario.toml``, figures) or a reproduced paper's directory.
    replay
        ``(result, scenario)`` to replay (its scene is also kept in
        ``replay.json``); default: the run saved in ``directory``, else a
        ``replay.json`` kept there by an earlier call (a paper's directory).
    title
        Page title (default from the metadata).
    frames
        Frames of the replay, sampled evenly over the run.
    """
    from cooplift.budgets import MAX_FRAMES, check_int
    from cooplift.report.animate import scene

    frames = check_int("frames", frames, low=1, high=MAX_FRAMES, what="draw {} frames")
    d = Path(directory)
    if not d.is_dir():
        raise ConfigError("DIR", "an existing run or report directory", str(d))
    mpath = d / "metrics.json"
    try:
        metrics = json.loads(mpath.read_text())
    except FileNotFoundError:
        raise ConfigError("DIR", "a directory with metrics.json", str(d)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(str(mpath), f"a readable JSON file ({err})") from None
    if not isinstance(metrics, dict):
        raise ConfigError(str(mpath), "a JSON object", type(metrics).__name__)
    meta = metrics.get("metadata") or {}
    note = ""
    kept = d / REPLAY_FILE
    if replay is not None:
        res, sc = replay
        data = scene(res, sc, frames=frames).to_dict()
        from cooplift.sim.outdir import STAGING_MARKER

        if (d / STAGING_MARKER).is_file():  # inside a result being written (reproduce)
            write_json_atomic(kept, data)  # so that `cooplift report DIR` can redraw it
    elif "groups" in metrics:
        data, note = _run_replay(d, metrics, frames)
    elif kept.is_file():
        try:
            data = json.loads(kept.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ConfigError(str(kept), f"a readable JSON file ({err})") from None
    else:
        data, note = None, "no single run in this directory"
    name = title or meta.get("scenario") or metrics.get("paper") or d.name
    page = render_report(metrics, _figures(d), data, title=f"cooplift report: {name}",
                         replay_note=note)  # fmt: skip
    return _publish(d, page)


def _publish(d: Path, page: str) -> Path:
    """Write ``report.html``: into a staging directory as it is, into an earlier result
    through its marker (:func:`cooplift.sim.outdir.add_to_result`), never over a file
    cooplift did not write."""
    from cooplift.sim.outdir import MARKER, STAGING_MARKER, add_to_result
    from cooplift.sim.result import publish

    target = d / REPORT_FILE
    if (d / MARKER).is_file():
        return add_to_result(d, REPORT_FILE, page.encode("utf-8"))
    if target.exists() and not (d / STAGING_MARKER).is_file():
        raise ConfigError(
            "DIR", f"a directory without a {REPORT_FILE} of its own (cooplift did not write it)",
            str(d),
        )  # fmt: skip
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".report.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(page)
        publish(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target
