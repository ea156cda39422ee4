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
import stat
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from cooplift.errors import ConfigError, ResultError
from cooplift.sim.result import write_json_atomic

__all__ = ["render_report", "replay3d_scripts", "replay_script", "write_replay", "write_report"]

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


def _asset(name: str) -> str:
    return resources.files("cooplift.report").joinpath(f"assets/{name}").read_text("utf-8")


def _data_module(source: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(source.encode("utf-8")).decode()


def replay3d_scripts() -> str:
    """The 3-D replay of a scene with meshes: three.js and its orbit controls as ``data:``
    modules of an import map (vendored in ``assets/three``, MIT), then ``replay3d.js``."""
    imports = {
        "three": _data_module(_asset("three/three.module.min.js")),
        "three/addons/OrbitControls.js": _data_module(_asset("three/OrbitControls.js")),
    }
    return (
        f'<script type="importmap">{_json_script({"imports": imports})}</script>\n'
        f'<script type="module">{_asset("replay3d.js")}</script>'
    )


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
    cols = [
        ("max_error_m", "max error [mm]", 1e3),
        ("rms_error_m", "RMS error [mm]", 1e3),
        ("max_input_norm", "max input norm", 1.0),
        ("saturated_fraction", "saturated [%]", 100.0),
    ]
    head = "<tr><th>group</th>" + "".join(f"<th>{c[1]}</th>" for c in cols) + "</tr>"
    rows = []
    for name, g in groups.items():
        cells = []
        for key, _, scale in cols:
            v = g.get(key)
            cells.append(_cell(None if v is None else float(v) * scale))
        rows.append(f"<tr><th>{html.escape(name)}</th>{''.join(cells)}</tr>")
    return f"<table>{head}{''.join(rows)}</table>"


#: Largest figure embedded [bytes] (the standard figures are about 100 kB).
MAX_FIGURE_BYTES = 32 * 2**20


def _figures(directory: Path) -> list[tuple[str, str]]:
    """The figures of ``directory``: regular files in it only, never through a symbolic link.

    A link (to a file outside the result or inside it), a FIFO or a figure larger
    than :data:`MAX_FIGURE_BYTES` is left out: a report never embeds a file the
    result folder does not itself hold.
    """
    from cooplift._files import read_regular

    class _Skip(Exception):
        pass

    out = []
    for p in sorted(directory.iterdir()):
        if p.suffix.lower() not in _FIGURES or p.name.startswith("."):
            continue
        try:
            if not stat.S_ISREG(os.lstat(p).st_mode):
                continue
            raw = read_regular(p, limit=MAX_FIGURE_BYTES, fail=_Skip, follow=False)
        except (OSError, _Skip):
            continue
        mime = "image/png" if p.suffix.lower() == ".png" else "image/gif"
        out.append((p.name, f"data:{mime};base64,{base64.b64encode(raw).decode('ascii')}"))
    return out


#: Characters written as JSON escapes inside a ``<script>`` element: with none of them
#: the text cannot end the element, open a comment (``<!--``) or enter HTML's
#: double-escaped script state (``<script`` after ``<!--``), whatever a name holds.
_SCRIPT_ESCAPES = {
    "<": "\\u003c",
    ">": "\\u003e",
    "&": "\\u0026",
    "\u2028": "\\u2028",
    "\u2029": "\\u2029",
}


def _json_script(data: Any) -> str:
    """``data`` as JSON text that is safe in every parsing state of a ``<script>`` element."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.translate(str.maketrans(_SCRIPT_ESCAPES))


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
        if replay.get("meshes"):
            parts.append(replay3d_scripts())
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _scenario_of(directory: Path, metadata: Mapping[str, Any]):
    from cooplift.scenarios import load_scenario
    from cooplift.scenarios.base import builtin_names, parse_scenario, read_toml

    path = directory / "scenario.toml"
    if os.path.islink(path):  # the result's own file, not one of the reader's it points at
        raise ResultError(str(path), "a regular file, not a symbolic link")
    if os.path.lexists(path):
        return parse_scenario(read_toml(path, what=str(path)))
    name = metadata.get("scenario")
    if isinstance(name, str) and name in builtin_names():
        return load_scenario(name)
    return None


def write_replay(result, scenario, directory: str | os.PathLike[str], *, frames: int = 240):
    """Keep the replay of a run in ``directory/replay.json``, drawn now; None if it cannot be.

    ``cooplift run`` calls it for a scenario that names a plugin: ``report``
    never imports a plugin's module, so the geometry its plant gives is kept
    with the result.  A plant without a drawing, or a plugin that fails when
    it is built again, leaves no replay (the result itself is never lost to it).
    """
    from cooplift.report.animate import scene

    try:
        data = scene(result, scenario, frames=frames, meshes=True).to_dict()
    except Exception:  # the replay is optional; the run's result is not
        return None
    return write_json_atomic(Path(directory) / REPLAY_FILE, data)


_REPLAY_KEYS = ("title", "dim", "time", "bounds", "layers")
#: Keys a replay may have besides :data:`_REPLAY_KEYS` (an ``arm_team`` run's meshes).
_OPTIONAL_KEYS = ("meshes",)
_LAYER_KEYS = ("name", "kind", "color", "width", "static", "trail", "dashed", "points", "data")


def _kept_replay(path: Path) -> dict[str, Any]:
    """A kept ``replay.json``: the scene's keys only, of the types the replay script reads."""
    from cooplift.sim.load import read_result_json

    doc = read_result_json(path)

    def bad(key: str, expected: str, got: Any = ...) -> ResultError:
        return ResultError(f"{path}:{key}", expected, got)

    for key in doc:
        if key not in _REPLAY_KEYS + _OPTIONAL_KEYS:
            raise bad(key, f"no such key (a replay has {', '.join(_REPLAY_KEYS)})")
    if "meshes" in doc and not isinstance(doc["meshes"], dict):
        raise bad("meshes", "an object", doc["meshes"])
    for key in _REPLAY_KEYS:
        if key not in doc:
            raise bad(key, "a key of every replay (it is missing)")
    if not isinstance(doc["title"], str):
        raise bad("title", "a string", doc["title"])
    if doc["dim"] not in (2, 3) or isinstance(doc["dim"], bool):
        raise bad("dim", "2 or 3", doc["dim"])
    for key in ("time", "bounds", "layers"):
        if not isinstance(doc[key], list):
            raise bad(key, "an array", doc[key])
    for i, layer in enumerate(doc["layers"]):
        if not isinstance(layer, dict):
            raise bad(f"layers[{i}]", "an object", layer)
        for key in layer:
            if key not in _LAYER_KEYS:
                raise bad(
                    f"layers[{i}].{key}", f"no such key (a layer has {', '.join(_LAYER_KEYS)})"
                )
    return doc


def _run_replay(directory: Path, metrics: Mapping[str, Any], frames: int):
    """The replay scene of a run directory, or ``(None, why not)``.

    Reads ``replay.json`` when the run kept one; otherwise draws the run from
    ``scenario.toml``, unless that names a plugin, whose module a report never
    imports (reading a result runs none of its code).
    """
    from cooplift.report.animate import scene
    from cooplift.scenarios import plugin_modules
    from cooplift.sim.load import load_result

    kept = directory / REPLAY_FILE
    series = any(os.path.lexists(directory / f) for f in _SERIES_FILES)
    if os.path.lexists(kept):
        if series:
            load_result(directory)  # a damaged result is an error, also with a replay kept
        return _kept_replay(kept), ""
    if not series:
        return None, "the run was saved without a time series (--timeseries none)"
    sc = _scenario_of(directory, metrics.get("metadata") or {})
    if sc is None:
        return None, "the scenario of this run is unknown (no scenario.toml)"
    res = load_result(directory)  # a damaged result: one line naming the file (ResultError)
    modules = sorted({m for _, _, m in plugin_modules(sc.model_dump(mode="json"))})
    if modules:
        return None, (
            f"the scenario names plugin modules ({', '.join(modules)}), which a report never "
            f"imports, and the run kept no {REPLAY_FILE}"
        )
    try:
        return scene(res, sc, frames=frames, meshes=True).to_dict(), ""
    except ResultError:
        raise
    except ConfigError as err:  # e.g. a kind without a drawing: the rest of the report stands
        return None, str(err)


_SERIES_FILES = ("timeseries.csv", "timeseries.npz", "timeseries.parquet")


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
    from cooplift._files import path_problem
    from cooplift.budgets import MAX_FRAMES, check_int
    from cooplift.report.animate import scene

    frames = check_int("frames", frames, low=1, high=MAX_FRAMES, what="draw {} frames")
    d = Path(directory)
    try:
        is_dir = d.is_dir()
    except OSError as err:
        raise ConfigError("DIR", path_problem(err), str(d)) from None
    if not is_dir:
        raise ConfigError("DIR", "an existing run or report directory", str(d))
    from cooplift.sim.load import check_metrics, read_result_json

    mpath = d / "metrics.json"
    if not os.path.lexists(mpath):
        raise ConfigError("DIR", "a directory with metrics.json", str(d))
    metrics = read_result_json(mpath)
    check_metrics(metrics, mpath)
    meta = metrics.get("metadata") or {}
    note = ""
    kept = d / REPLAY_FILE
    if replay is not None:
        res, sc = replay
        data = scene(res, sc, frames=frames, meshes=True).to_dict()
        from cooplift.sim.outdir import STAGING_MARKER

        if (d / STAGING_MARKER).is_file():  # inside a result being written (reproduce)
            write_json_atomic(kept, data)  # so that `cooplift report DIR` can redraw it
    elif "groups" in metrics:
        data, note = _run_replay(d, metrics, frames)
    elif os.path.lexists(kept):
        data = _kept_replay(kept)
    else:
        data, note = None, "no single run in this directory"
    name = title or meta.get("scenario") or metrics.get("paper") or d.name
    name = str(name)
    page = render_report(
        metrics, _figures(d), data, title=f"cooplift report: {name}", replay_note=note
    )
    return _publish(d, page)


def _publish(d: Path, page: str) -> Path:
    """Write ``report.html``: into a staging directory as it is, into an earlier result
    through its marker (:func:`cooplift.sim.outdir.add_to_result`), never over a file
    cooplift did not write."""
    from cooplift._files import write_atomic
    from cooplift.sim.outdir import MARKER, STAGING_MARKER, add_to_result

    target = d / REPORT_FILE
    if os.path.lexists(d / MARKER):
        return add_to_result(d, REPORT_FILE, page.encode("utf-8"))
    staging = (d / STAGING_MARKER).is_file()  # inside a result cooplift is writing
    try:
        return write_atomic(target, page, replace=staging)
    except FileExistsError:
        raise ConfigError(
            "DIR",
            f"a directory without a {REPORT_FILE} of its own (cooplift did not write it)",
            str(d),
        ) from None
