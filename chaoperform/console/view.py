"""The figure as the console draws it: MJCF geoms placed by forward kinematics of a gated setpoint.

`FigureView.shapes()` describes each drawable geom once (kind, radius, colour); `FigureView.pose(angles)`
runs `mujoco.mj_kinematics` on the console's own MjData for one setpoint (rad, servo order) and returns
every geom's points in world metres: a capsule or cylinder its two axis end points, a sphere its centre, a
box its 8 corners. The page projects and draws them; nothing here touches the runtime's model or data.
"""

from __future__ import annotations

import itertools

import mujoco
import numpy as np

KINDS = {int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "capsule",
         int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere", int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "sphere",
         int(mujoco.mjtGeom.mjGEOM_BOX): "box"}
CORNERS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))     # (8, 3) unit box corners
DIGITS = 4                                                             # 0.1 mm in the page's numbers


class FigureView:
    """Forward kinematics of one figure's stand-mounted model, on a private MjData."""

    def __init__(self, figure) -> None:
        self.model = figure.load_model()
        self.data = mujoco.MjData(self.model)
        self.qpos_at = figure.qpos_addresses(self.model)
        self.geoms = [g for g in range(self.model.ngeom) if int(self.model.geom_type[g]) in KINDS]

    def _rgba(self, geom: int) -> list[float]:
        material = int(self.model.geom_matid[geom])
        rgba = self.model.mat_rgba[material] if material >= 0 else self.model.geom_rgba[geom]
        return [round(float(c), 3) for c in rgba]

    def shapes(self) -> list[dict]:
        """Per drawable geom: name, kind ("capsule", "sphere" or "box"), radius (m) and colour (RGBA 0..1)."""
        m = self.model
        return [{"name": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}",
                 "kind": KINDS[int(m.geom_type[g])], "radius": round(float(m.geom_size[g][0]), DIGITS),
                 "body": int(m.geom_bodyid[g]), "rgba": self._rgba(g)} for g in self.geoms]

    def pose(self, angles: np.ndarray) -> list[list[float]]:
        """Each drawable geom's points, flattened [x0, y0, z0, x1, ...] in metres, for joint `angles`."""
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        d.qpos[self.qpos_at] = angles
        mujoco.mj_kinematics(m, d)
        out = []
        for g in self.geoms:
            centre, rotation, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
            kind = KINDS[int(m.geom_type[g])]
            if kind == "capsule":
                axis = rotation[:, 2] * size[1]
                points = np.stack([centre - axis, centre + axis])
            elif kind == "sphere":
                points = centre[None, :]
            else:
                points = centre + (CORNERS * size) @ rotation.T
            out.append(np.round(points, DIGITS).ravel().tolist())
        return out
