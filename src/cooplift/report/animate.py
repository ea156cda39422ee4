"""Animations of a run: arms as stick figures, quadrotor teams in 3-D.

:func:`scene` turns a result and its scenario into a kind-independent list of
drawable layers (polylines and points per frame, static paths and growing
trails, all in world coordinates [m]); :func:`animate` draws that scene with
matplotlib into a GIF (always, pillow) and an MP4 (with an ffmpeg: the one
the optional extra ``video`` installs, ``imageio-ffmpeg``, or one on the
PATH; :func:`ffmpeg_executable`); the interactive HTML report
(:mod:`cooplift.report.html`) replays the same scene in the browser.

What is drawn, per kind:

``single_arm`` / ``dual_arm``
    Each arm's links from the base through the joints to the end effector
    (joint positions from :meth:`PlanarArm.joint_positions`), the payload
    (the point mass at the tip, or the shared object between the two grasps),
    the desired end-effector path (dashed) and the path travelled.
``quad_team``
    Each quadrotor's arms and rotors (attitude from the state), the payload
    (bars from its centre to the grasp points), the desired payload or
    vehicle path and the path travelled, in 3-D.
``arm_team``
    Each arm from its base through its joint origins to its tip frame, the object's
    box, the desired and travelled paths of the object, in 3-D; for the report also
    the URDF meshes (:mod:`cooplift.report.arm_team_scene`).
a plant with ``drawing(states)`` (``cable_team``)
    What the plant names (the cable team: cables, payload outline, vehicles), with
    the desired and travelled payload paths, in 3-D.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cooplift.errors import ConfigError

__all__ = ["Layer", "Scene", "animate", "ffmpeg_executable", "scene"]

NAN3 = (math.nan, math.nan, math.nan)


@dataclass
class Layer:
    """One drawable: ``data`` is ``(F, P, 3)`` (one polyline or point set per frame, NaN
    rows break a polyline) or ``(P, 3)`` when ``static``; a ``trail`` is ``(F, 3)`` shown up
    to the current frame."""

    name: str
    data: np.ndarray
    kind: str = "line"  # "line" | "points"
    color: str = "#1f77b4"
    width: float = 1.5
    static: bool = False
    trail: bool = False
    dashed: bool = False


@dataclass
class Scene:
    """Frames of a run ready to draw (see :func:`scene`)."""

    title: str
    dim: int
    time: np.ndarray
    layers: list[Layer] = field(default_factory=list)
    #: Meshes and their placements per frame, for the report's WebGL replay
    #: (:func:`cooplift.report.arm_team_scene.arm_meshes`); None: lines only.
    meshes: dict[str, Any] | None = None

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        pts = np.vstack([ly.data.reshape(-1, 3) for ly in self.layers])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if not pts.size:
            return np.full(3, -1.0), np.full(3, 1.0)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.08 * float(np.max(hi - lo)) + 0.05
        return lo - pad, hi + pad

    def to_dict(self, digits: int = 4) -> dict[str, Any]:
        """JSON-ready form (NaN as ``null``), used by the HTML replay."""

        def arr(a: np.ndarray):
            r = np.round(a, digits)
            return [
                [None if not math.isfinite(v) else float(v) for v in row]
                for row in r.reshape(-1, 3)
            ]

        lo, hi = self.bounds
        return {
            "title": self.title,
            "dim": self.dim,
            "time": [round(float(t), 6) for t in self.time],
            "bounds": [lo.round(digits).tolist(), hi.round(digits).tolist()],
            "layers": [
                {
                    "name": ly.name,
                    "kind": ly.kind,
                    "color": ly.color,
                    "width": ly.width,
                    "static": ly.static,
                    "trail": ly.trail,
                    "dashed": ly.dashed,
                    "points": int(ly.data.shape[-2]) if ly.data.ndim == 3 else 0,
                    "data": arr(ly.data),
                }
                for ly in self.layers
            ],
        } | ({} if self.meshes is None else {"meshes": self.meshes})


def _frames(n: int, frames: int) -> np.ndarray:
    return np.unique(np.linspace(0, max(n - 1, 0), max(1, min(frames, n))).astype(int))


def _xy0(a: np.ndarray) -> np.ndarray:
    """Planar points ``(..., 2)`` as 3-D points in the plane z = 0."""
    return np.concatenate([a, np.zeros((*a.shape[:-1], 1))], axis=-1)


def _paths(res, idx: np.ndarray, dim: int) -> list[Layer]:
    """Desired (dashed, static) and travelled (trail) path of each task group."""
    out = []
    for k, (name, sl) in enumerate(res.task_groups.items()):
        cols = range(res.task.shape[1])[sl]
        if len(cols) < 2:
            continue
        want = res.task_reference[:, sl][:, :dim]
        got = res.task[:, sl][:, :dim]
        if dim == 2:
            want, got = _xy0(want), _xy0(got)
        out.append(
            Layer(f"{name} desired", want, color="#888888", width=1.0, static=True, dashed=True)
        )
        out.append(Layer(f"{name} path", got[idx], color=f"C{k}", width=1.2, trail=True))
    return out


def _arm_layers(arms, qs: list[np.ndarray], colors) -> list[Layer]:
    layers = []
    for arm, q, c in zip(arms, qs, colors):
        pts = np.array([arm.joint_positions(qi) for qi in q])  # (F, 4, 2)
        layers.append(Layer("arm", _xy0(pts), color=c, width=3.0))
        layers.append(Layer("joints", _xy0(pts[:, :3]), kind="points", color="#333333", width=4.0))
    return layers


def _drawn_arm(plant: Any) -> Any:
    """The planar arm model a one-arm plant draws with: the first ``arm`` attribute, followed
    through wrappers (a plugin plant wrapping the built-in one), that has ``joint_positions``."""
    obj = plant
    for _ in range(4):
        obj = getattr(obj, "arm", None)
        if obj is None:
            return None
        if callable(getattr(obj, "joint_positions", None)):
            return obj
    return None


def _arm_scene(res, prep, idx, title: str) -> Scene:
    plant = prep.plant
    X = res.states[idx]
    layers = _paths(res, idx, 2)
    arm = _drawn_arm(plant)
    if arm is not None:  # one arm
        layers += _arm_layers([arm], [X[:, :3]], ["#4c72b0"])
        tips = np.array([arm.joint_positions(q)[3] for q in X[:, :3]])
        if arm.params.payload > 0:
            layers.append(
                Layer("payload", _xy0(tips[:, None, :]), kind="points", color="#8c564b", width=9.0)
            )
    else:  # two arms: plant state [qL, qR, qdL, qdR]
        model = plant.model
        layers += _arm_layers(model.arms, [X[:, 0:3], X[:, 3:6]], ["#4c72b0", "#55a868"])
        tips = np.array(
            [[a.joint_positions(q)[3] for a, q in zip(model.arms, (x[0:3], x[3:6]))] for x in X]
        )
        if model.obj is not None and getattr(plant, "mode", "") != "independent":
            layers.append(Layer("object", _xy0(tips), color="#8c564b", width=7.0))
        else:
            for k, arm in enumerate(model.arms):
                if arm.params.payload > 0:
                    layers.append(
                        Layer(
                            "payload",
                            _xy0(tips[:, k : k + 1]),
                            kind="points",
                            color="#8c564b",
                            width=9.0,
                        )
                    )
    return Scene(title, 2, res.time[idx], layers)


def _cross(center: np.ndarray, R: np.ndarray, arm: float, yaw: float) -> tuple[list, list]:
    cy, sy = math.cos(yaw), math.sin(yaw)
    seg, rotors = [], []
    for v in ([cy, sy, 0.0], [-sy, cy, 0.0]):
        e = R @ (arm * np.array(v))
        seg += [center - e, center + e, NAN3]
        rotors += [center - e, center + e]
    return seg, rotors


def _team_scene(res, prep, sc, idx, title: str) -> Scene:
    from cooplift.plants.quad_team import quaternion_from_euler, rotation_matrix

    plant = prep.plant
    X = res.states[idx]
    layers = _paths(res, idx, 3)
    arm = sc.quadrotor.params().arm_length
    frames_b, frames_p, frames_r = [], [], []
    if hasattr(plant, "quad_positions"):  # the rigid team: state [p, v, quaternion, omega]
        yaws = plant.params.yaws
        for x in X:
            R = rotation_matrix(x[6:10])
            Q = plant.quad_positions(x)
            c = plant.task_output(x)
            bars, rot, body = [], [], []
            for k, q in enumerate(Q):
                bars += [c, q, NAN3]
                s, r = _cross(q, R, arm, float(yaws[k]))
                body += s
                rot += r
            frames_p.append(bars)
            frames_b.append(body)
            frames_r.append(rot)
    else:  # separate vehicles flying to their grasp points (models.md §1 states, 12 each)
        from cooplift.plants.quadrotor import PHI, PSI, THETA
        from cooplift.plants.quadrotor import X as IX
        from cooplift.plants.quadrotor import Y as IY
        from cooplift.plants.quadrotor import Z as IZ

        n = plant.n_states // 12
        base = np.asarray(sc.grasp.payload_position, dtype=float)
        grasp = [base + np.asarray(q.position, dtype=float) for q in sc.quadrotors]
        static = []
        for g in grasp:
            static += [base, g, NAN3]
        layers.append(Layer("payload", np.array(static), color="#8c564b", width=4.0, static=True))
        for x in X:
            body, rot = [], []
            for k in range(n):
                s12 = x[12 * k : 12 * k + 12]
                R = rotation_matrix(quaternion_from_euler(s12[PHI], s12[THETA], s12[PSI]))
                s, r = _cross(s12[[IX, IY, IZ]], R, arm, 0.0)
                body += s
                rot += r
            frames_b.append(body)
            frames_r.append(rot)
    if frames_p:
        layers.append(Layer("payload", np.array(frames_p, dtype=float), color="#8c564b", width=4.0))
    layers.append(
        Layer("quadrotor arms", np.array(frames_b, dtype=float), color="#c44e52", width=2.0)
    )
    layers.append(
        Layer("rotors", np.array(frames_r, dtype=float), kind="points", color="#222222", width=4.0)
    )
    return Scene(title, 3, res.time[idx], layers)


def _check_run(result: Any, scenario: Any) -> None:
    from cooplift import _arguments as check
    from cooplift.sim.result import SimulationResult

    if not isinstance(result, SimulationResult):
        raise TypeError(
            f"result: expected a SimulationResult (scenario.run(), cooplift.load_result), "
            f"got {type(result).__name__}"
        )
    check.scenario("scenario", scenario)


#: Colours of the layers a plant's ``drawing`` names (others: matplotlib's cycle).
DRAWN_COLORS = {"cables": "#444444", "payload": "#8c564b", "quadrotors": "#c44e52"}


def _drawn_scene(res, plant, idx, title: str) -> Scene:
    """Layers from ``plant.drawing(states)``: name -> ``("line" | "points", (F, P, 3))``."""
    layers = _paths(res, idx, 3)
    for k, (name, (kind, data)) in enumerate(plant.drawing(res.states[idx]).items()):
        layers.append(
            Layer(
                name,
                np.asarray(data, dtype=float),
                kind=kind,
                color=DRAWN_COLORS.get(name, f"C{k + 2}"),
                width=4.0 if kind == "points" else 1.5,
            )
        )
    return Scene(title, 3, res.time[idx], layers)


def scene(
    result, scenario, *, frames: int = 60, title: str | None = None, meshes: bool = False
) -> Scene:
    """The drawable frames of ``result``, a run of ``scenario``.

    Parameters
    ----------
    result
        A :class:`~cooplift.sim.SimulationResult` (also a partial one).
    scenario
        The scenario that produced it (its plant gives the geometry).
    frames
        Number of frames sampled evenly over the run.
    meshes
        Also the arms' URDF meshes and their placements (``arm_team``; for the
        report's WebGL replay, :mod:`cooplift.report.arm_team_scene`).

    Raises
    ------
    ConfigError
        For a scenario kind or plant without a drawing (one line, naming it).
    """
    _check_run(result, scenario)
    if not result.time.size:
        raise ConfigError("result", "a run with at least one sample to animate")
    from cooplift.budgets import MAX_FRAMES, check_int

    frames = check_int("frames", frames, low=1, high=MAX_FRAMES, what="draw {} frames")
    idx = _frames(result.time.size, int(frames))
    prep = scenario.prepare()
    label = title or scenario.name or scenario.kind
    plant = prep.plant
    if result.states.shape[1] != plant.n_states:
        raise ConfigError(
            "result", f"a run of this scenario ({plant.n_states} states)", result.states.shape[1]
        )
    if scenario.kind in ("single_arm", "dual_arm") and (
        _drawn_arm(plant) is not None or hasattr(getattr(plant, "model", None), "arms")
    ):
        return _arm_scene(result, prep, idx, label)
    if scenario.kind == "quad_team":
        return _team_scene(result, prep, scenario, idx, label)
    if scenario.kind == "arm_team":
        from cooplift.report.arm_team_scene import arm_meshes, arm_team_layers

        layers = arm_team_layers(result, prep, scenario, idx)
        mesh = arm_meshes(result, prep, scenario, idx) if meshes else None
        return Scene(label, 3, result.time[idx], layers, meshes=mesh)
    if callable(getattr(plant, "drawing", None)):  # a plant that draws itself (cable_team)
        return _drawn_scene(result, plant, idx, label)
    raise ConfigError(
        "plant",
        "a plant with a drawing (a built-in one, or a plugin whose `arm` attribute "
        "is the built-in arm plant or a PlanarArm)",
        f"{scenario.kind} plant {type(plant).__name__} ({type(plant).__module__})",
    )


def _draw(sc: Scene, size: tuple[float, float]):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    lo, hi = sc.bounds
    if sc.dim == 3:
        ax = fig.add_subplot(1, 1, 1, projection="3d")
        ax.set_zlim(lo[2], hi[2])
        ax.set_zlabel("z [m]")
    else:
        ax = fig.add_subplot(1, 1, 1)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    handles = []
    for ly in sc.layers:
        style = "--" if ly.dashed else "-"
        if ly.kind == "points":
            h = ax.plot(
                [], [], *([[]] if sc.dim == 3 else []), "o", color=ly.color, ms=ly.width, ls="none"
            )[0]
        else:
            h = ax.plot([], [], *([[]] if sc.dim == 3 else []), style, color=ly.color, lw=ly.width)[
                0
            ]
        handles.append(h)
    title = ax.set_title("")
    return fig, ax, handles, title


def _set(h, pts: np.ndarray, dim: int) -> None:
    if dim == 3:
        h.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
    else:
        h.set_data(pts[:, 0], pts[:, 1])


#: Size of an animation's frames [inches] (the 3-D figure is 5.5 x 5).
_FIGSIZE_IN = (6.0, 5.0)


def ffmpeg_executable() -> str | None:
    """The ffmpeg that writes the MP4, or None when there is none.

    The one bundled by ``imageio-ffmpeg`` (``pip install 'cooplift[video]'``,
    :func:`imageio_ffmpeg.get_ffmpeg_exe`) first, else an ``ffmpeg`` on the
    PATH.
    """
    import shutil

    try:
        import imageio_ffmpeg
    except ModuleNotFoundError:
        pass
    else:
        try:
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError:  # the package without a binary for this platform
            exe = None
        if exe and Path(exe).is_file():
            return str(exe)
    return shutil.which("ffmpeg")


def animate(
    result,
    scenario,
    path: str | os.PathLike[str],
    *,
    frames: int | None = None,
    fps: int = 12,
    dpi: int = 70,
    mp4: bool | None = None,
    title: str | None = None,
) -> list[Path]:
    """Write the run's animation: ``path`` (a ``.gif``) and, with an ffmpeg, the ``.mp4`` beside it.

    Parameters
    ----------
    result, scenario
        The run and the scenario that produced it (see :func:`scene`).
    path
        The GIF to write (written to a temporary file, then renamed).
    frames, fps, dpi
        Frame count (sampled evenly over the run; default ``fps`` frames per
        simulated second, at least 12 and at most 120), frame rate and
        resolution, each within its limit in :mod:`cooplift.budgets` (all
        frames together at most ``MAX_ANIMATION_PIXELS`` pixels: the GIF
        writer holds every frame), checked before anything is drawn.
    mp4
        Also write ``path.with_suffix(".mp4")`` (H.264 by the ffmpeg of
        :func:`ffmpeg_executable`): ``None`` (default) when an ffmpeg is
        found, ``True`` to require one, ``False`` never.

    Returns
    -------
    list of Path
        The files written.
    """
    import tempfile

    from matplotlib import rc_context
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    from cooplift.budgets import (
        MAX_ANIMATION_DPI,
        MAX_ANIMATION_FPS,
        MAX_ANIMATION_PIXELS,
        MAX_FRAMES,
        check_count,
        check_int,
    )
    from cooplift.sim.result import publish

    _check_run(result, scenario)
    fps = check_int("fps", fps, low=1, high=MAX_ANIMATION_FPS, what="show {} frames per second")
    dpi = check_int("dpi", dpi, low=10, high=MAX_ANIMATION_DPI, what="draw at {} dpi")
    if frames is not None:
        frames = check_int("frames", frames, low=1, high=MAX_FRAMES, what="draw {} frames")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ConfigError("path", "a .gif file name", str(path))
    if frames is None:
        duration = float(result.time[-1] - result.time[0]) if result.time.size else 0.0
        frames = int(min(120, max(12, round(fps * duration))))
    w, h = _FIGSIZE_IN
    px = frames * round(w * dpi) * round(h * dpi)
    check_count(
        "frames, dpi", px, MAX_ANIMATION_PIXELS, f"hold {{}} pixels ({frames} frames at {dpi} dpi)"
    )
    sc = scene(result, scenario, frames=frames, title=title)
    ffmpeg = ffmpeg_executable() if mp4 is not False else None
    if mp4 and ffmpeg is None:
        raise ConfigError(
            "mp4",
            "an ffmpeg for an MP4: pip install 'cooplift[video]' (or ffmpeg on the PATH; "
            "the GIF needs nothing)",
        )
    want_mp4 = ffmpeg is not None
    fig, _, handles, ttl = _draw(sc, (5.5, 5.0) if sc.dim == 3 else _FIGSIZE_IN)
    for h, ly in zip(handles, sc.layers):
        if ly.static:
            _set(h, ly.data, sc.dim)

    def draw(j: int):
        for h, ly in zip(handles, sc.layers):
            if ly.static:
                continue
            _set(h, ly.data[: j + 1] if ly.trail else ly.data[j], sc.dim)
        ttl.set_text(f"{sc.title}: t = {sc.time[j]:.2f} s")
        return handles

    anim = FuncAnimation(fig, draw, frames=len(sc.time), blit=False)
    written = []
    targets: list[tuple[Path, Any]] = [(path, PillowWriter(fps=fps))]
    if want_mp4:
        targets.append((path.with_suffix(".mp4"), FFMpegWriter(fps=fps)))
    for target, writer in targets:
        fd, tmp = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.stem}.", suffix=target.suffix
        )
        os.close(fd)
        try:
            # matplotlib's FFMpegWriter runs rcParams["animation.ffmpeg_path"]
            with rc_context({"animation.ffmpeg_path": ffmpeg or "ffmpeg"}):
                anim.save(tmp, writer=writer, dpi=dpi)
            publish(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        written.append(target)
    return written
