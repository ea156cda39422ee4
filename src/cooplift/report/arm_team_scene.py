"""What a replay or an animation of an ``arm_team`` run draws: the arms and the object.

Two parts:

- line layers (:class:`~cooplift.report.animate.Layer`), for the GIF/MP4 of ``--animate``
  and the canvas replay: each arm as a polyline from its base through its joint origins to
  its tip frame, the object's box as its 12 edges, and the object's desired and travelled
  paths;
- the arms' URDF visual meshes, for the report's WebGL replay (three.js): each mesh once,
  decimated to at most :data:`~cooplift.budgets.REPLAY_MESH_TRIANGLES` triangles
  (``fast-simplification``, the ``urdf`` extra; without it a larger mesh is left out), and
  per frame the world placement of each of its instances.  Pinocchio reads the URDF's
  ``<visual>`` geometry (``buildGeomFromUrdf``) and reduces it with the same locked joints
  as the arm's dynamics (:func:`~cooplift.plants.urdf_model.reduced_pinocchio_model`), so
  a gripper's fingers ride on the hand.  The placements come from cooplift's own kinematics
  kernel (``joint_placements``) on the run's joint angles; the tests check them against
  Pinocchio's ``updateGeometryPlacements``.

An arm whose meshes cannot be read (a URDF without ``<visual>`` meshes, a missing mesh
file) is drawn by its lines alone; :func:`arm_meshes` says why in ``notes``.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["arm_meshes", "arm_team_layers"]

_EDGES = [
    (0, 1),
    (1, 3),
    (3, 2),
    (2, 0),
    (4, 5),
    (5, 7),
    (7, 6),
    (6, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
]
_ARM_COLORS = (
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#9467bd",
    "#ff7f0e",
    "#17becf",
    "#e377c2",
    "#bcbd22",
)


def _placements(team, q) -> tuple[np.ndarray, np.ndarray]:
    from cooplift.plants import chain_kernels as CHAIN

    n = team.n
    Rw, pw = np.empty((n, 3, 3)), np.empty((n, 3))
    CHAIN.joint_placements(team.topo, team.body, np.asarray(q, dtype=float), Rw, pw)
    return Rw, pw


def arm_team_layers(res, prep, scenario, idx) -> list:
    """Line layers of the frames ``idx`` of ``res``, a run of ``scenario`` (prepared: ``prep``)."""
    from cooplift.report.animate import Layer, _paths

    team = prep.plant.team
    n = team.n
    nan = np.full(3, np.nan)
    bases = [np.asarray(a.base.xyz, dtype=float) for a in scenario.arms]
    arms: list[list[np.ndarray]] = [[] for _ in range(team.n_arms)]
    boxes = []
    half = 0.5 * np.asarray(team.obj.size)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for x in res.states[idx]:
        Rw, pw = _placements(team, x[:n])
        for k in range(team.n_arms):
            s = team.arm_slice(k)
            tip_joint = int(team.tips[k])
            tip = pw[tip_joint] + Rw[tip_joint] @ team.tipp[k]
            arms[k].append(np.vstack([bases[k], pw[s], tip]))
        u = team.unpack(x)
        c = u["p_o"] + (u["R_o"] @ (corners * half).T).T
        boxes.append(np.vstack([row for a, b in _EDGES for row in (c[a], c[b], nan)]))
    layers = _paths(res, idx, 3)
    for k in range(team.n_arms):
        layers.append(
            Layer(
                f"arm{k} {team.arms[k].name}",
                np.array(arms[k]),
                color=_ARM_COLORS[k % len(_ARM_COLORS)],
                width=2.5,
            )
        )
    layers.append(Layer("object", np.array(boxes), color="#8c564b", width=1.5))
    return layers


def _package_dirs(urdf: Path) -> list[str]:
    """Folders that ``package://`` mesh names resolve against: the file's ancestors."""
    return [str(p) for p in urdf.resolve().parents]


@functools.lru_cache(maxsize=16)
def _robot_meshes(urdf: str, tip: str, stamp: int, budget: int) -> tuple[list, list, str]:
    """``(meshes, instances, note)`` of one URDF: meshes ``(name, rgba, V (m, 3), F (t, 3))``,
    instances ``(mesh index, joint or -1 for the base, R, p)`` in the arm's own indices."""
    import pinocchio as pin

    from cooplift.plants.urdf_model import reduced_pinocchio_model

    path = Path(urdf)
    full = pin.buildModelFromUrdf(str(path))
    geom = pin.buildGeomFromUrdf(
        full, str(path), pin.GeometryType.VISUAL, package_dirs=_package_dirs(path)
    )
    reduced = reduced_pinocchio_model(path, tip)
    keep = {full.getJointId(name) for name in reduced.names[1:]}
    lock = [j for j in range(1, full.njoints) if j not in keep]
    if lock:
        _, geom = pin.buildReducedModel(full, geom, lock, pin.neutral(full))
    meshes: list = []
    instances: list = []
    seen: dict[str, int] = {}
    skipped = []
    for o in geom.geometryObjects:
        g = o.geometry
        if not hasattr(g, "num_tris") or g.num_tris == 0:
            skipped.append(o.name)
            continue
        key = f"{o.meshPath}|{tuple(np.round(o.meshScale, 9))}"
        if key not in seen:
            V = np.asarray(g.vertices(), dtype=float)
            tris = (g.tri_indices(i) for i in range(g.num_tris))
            F = np.array([[t[0], t[1], t[2]] for t in tris], dtype=np.int64)
            if len(F) > budget:
                try:
                    import fast_simplification
                except ImportError:
                    skipped.append(o.name)
                    continue
                V, F = fast_simplification.simplify(V, F, target_reduction=1.0 - budget / len(F))
                V, F = np.asarray(V, dtype=float), np.asarray(F, dtype=np.int64)
            if len(F) > budget:
                skipped.append(o.name)
                continue
            seen[key] = len(meshes)
            meshes.append((Path(o.meshPath).stem, tuple(float(c) for c in o.meshColor), V, F))
        M = o.placement
        instances.append(
            (seen[key], int(o.parentJoint) - 1, np.array(M.rotation), np.array(M.translation))
        )
    note = f"left out (no mesh or beyond the budget): {', '.join(skipped)}" if skipped else ""
    return meshes, instances, note


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def arm_meshes(res, prep, scenario, idx, *, digits: int = 5) -> dict[str, Any] | None:
    """The URDF meshes of the arms and their placements at the frames ``idx``, or None.

    Returns
    -------
    dict or None
        ``{"geometries": [{"name", "color" (rgba), "positions" (flat, m), "indices"
        (flat)}], "instances": [{"geometry", "arm", "frames": [[px, py, pz, qx, qy, qz,
        qw], ...]}], "notes": [...]}`` in world coordinates, or None when no arm has a
        mesh that can be read.
    """
    from cooplift.budgets import REPLAY_MESH_TRIANGLES

    team = prep.plant.team
    n = team.n
    geometries: list[dict[str, Any]] = []
    per_arm: list[list[tuple[int, int, np.ndarray, np.ndarray]]] = []
    notes: list[str] = []
    index: dict[tuple[str, int], int] = {}
    for k, arm in enumerate(team.arms):
        try:
            stamp = Path(arm.urdf).stat().st_mtime_ns
            meshes, inst, note = _robot_meshes(
                arm.urdf, arm.tip_frame, stamp, REPLAY_MESH_TRIANGLES
            )
        except Exception as err:  # a replay without meshes still replays the run
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            notes.append(f"arm {k} ({arm.name}): no meshes ({first[:160]})")
            per_arm.append([])
            continue
        if note:
            notes.append(f"arm {k} ({arm.name}): {note}")
        local = []
        for mi, joint, R, p in inst:
            key = (arm.urdf, mi)
            if key not in index:
                name, rgba, V, F = meshes[mi]
                index[key] = len(geometries)
                geometries.append(
                    {
                        "name": name,
                        "color": [round(c, 4) for c in rgba],
                        "positions": [round(float(v), digits) for v in V.ravel()],
                        "indices": [int(i) for i in F.ravel()],
                    }
                )
            local.append((index[key], joint, R, p))
        per_arm.append(local)
    if not geometries:
        return None
    instances = []
    bases = [a.base.matrix() for a in scenario.arms]
    frames: list[list[list[float]]] = [[] for k in range(team.n_arms) for _ in per_arm[k]]
    for x in res.states[idx]:
        Rw, pw = _placements(team, x[:n])
        j = 0
        for k, local in enumerate(per_arm):
            Rb, pb = bases[k]
            off = int(team.offsets[k])
            for _, joint, R, p in local:
                if joint < 0:
                    Rp, pp = Rb, pb
                else:
                    Rp, pp = Rw[off + joint], pw[off + joint]
                q = _quat_xyzw(Rp @ R)
                pos = pp + Rp @ p
                row = np.concatenate([pos, q]).round(digits)
                frames[j].append([float(v) for v in row])
                j += 1
    j = 0
    for k, local in enumerate(per_arm):
        for gi, _, _, _ in local:
            instances.append({"geometry": gi, "arm": k, "frames": frames[j]})
            j += 1
    triangles = sum(len(g["indices"]) // 3 for g in geometries)
    return {
        "geometries": geometries,
        "instances": instances,
        "notes": notes,
        "triangles": triangles,
    }
