"""The robot in a viser scene, drawn from its MJCF geoms, posed by MuJoCo forward kinematics.

Every visual geom of the model (box, sphere, capsule, cylinder, ellipsoid, mesh: the same
primitives MuJoCo renders) becomes a triangle mesh attached to its body's frame; posing the
robot moves only the body frames. A second instance drawn translucent is the "ghost" of a
reference.
"""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh

from mimic_envs.robots import RobotSpec

GHOST_COLOR = (90, 160, 255)


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """Triangle mesh of geom ``g`` in its own frame, or None for planes / unsupported types."""
    t = int(model.geom_type[g])
    size = model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2.0 * size)
    if t == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if t == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=(12, 12))
    if t == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
    if t == G.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(size)
        return m
    if t == G.mjGEOM_MESH:
        mid = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf], process=False
        )
    return None


class RobotScene:
    """One drawn robot under ``name`` in ``server``'s scene.

    Args:
        server: the ``viser.ViserServer``.
        spec: the robot.
        name: scene path prefix.
        ghost: draw translucent in one colour (a reference shown beside the robot).
    """

    def __init__(self, server, spec: RobotSpec, name: str = "/robot", ghost: bool = False):
        self.spec = spec
        self.model = spec.compile_model()
        self.data = mujoco.MjData(self.model)
        self.name = name
        self._bodies: dict[int, object] = {}
        self._root = server.scene.add_frame(name, show_axes=False)
        m = self.model
        for g in range(m.ngeom):
            body = int(m.geom_bodyid[g])
            if body == 0 or m.geom_group[g] > 2:  # the floor, and hidden groups
                continue
            mesh = geom_mesh(m, g)
            if mesh is None:
                continue
            if body not in self._bodies:
                self._bodies[body] = server.scene.add_frame(f"{name}/body{body}", show_axes=False)
            rgba = m.geom_rgba[g]
            color = GHOST_COLOR if ghost else tuple(int(255 * c) for c in rgba[:3])
            server.scene.add_mesh_simple(
                f"{name}/body{body}/geom{g}",
                vertices=np.asarray(mesh.vertices, dtype=np.float32),
                faces=np.asarray(mesh.faces, dtype=np.uint32),
                color=color,
                opacity=0.35 if ghost else None,
                position=m.geom_pos[g],
                wxyz=m.geom_quat[g],
                cast_shadow=not ghost,
            )

    @property
    def visible(self) -> bool:
        return bool(self._root.visible)

    @visible.setter
    def visible(self, value: bool) -> None:
        self._root.visible = bool(value)

    def set_state(
        self,
        base_pos: np.ndarray,
        base_quat: np.ndarray,
        joint_pos: np.ndarray,
        offset: np.ndarray | None = None,
    ) -> None:
        """Pose the robot: base position / quaternion (world), leg angles (12,)."""
        qpos = np.array(self.spec.home_qpos)
        qpos[0:3] = base_pos
        qpos[3:7] = base_quat
        qpos[self.spec.leg_qpos_adr] = joint_pos
        self.set_qpos(qpos, offset)

    def set_qpos(self, qpos: np.ndarray, offset: np.ndarray | None = None) -> None:
        """Pose the robot from a full MuJoCo ``qpos`` (wheels included)."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        shift = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
        for body, frame in self._bodies.items():
            frame.position = self.data.xpos[body] + shift
            frame.wxyz = self.data.xquat[body]


def add_ground(server, size: float = 20.0) -> None:
    """The floor plane z = 0 with a grid of 0.25 m cells and 1 m sections."""
    server.scene.add_grid(
        "/ground",
        width=size,
        height=size,
        cell_size=0.25,
        section_size=1.0,
        plane_color=(225, 228, 232),
        plane_opacity=1.0,
        cell_color=(180, 184, 190),
        section_color=(140, 144, 150),
    )
