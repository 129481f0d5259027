"""Scene -> MuJoCo model with ``mujoco.MjSpec`` (a new layout per episode costs milliseconds).

The UAV is a mocap body carrying a cage sphere (geom group 3, hidden from the camera, excluded
from every ray by ``bodyexclude``) and the forward camera. Scene geoms have no contacts
(``contype = conaffinity = 0``): collisions are computed exactly by the flight layer from the
scene's own distance field, because MuJoCo collides meshes as convex hulls and gives mocap bodies
no contacts (``docs/simulator.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from caveat.geometry.transforms import mat_to_quat
from caveat.sim.configuration import CameraConfig
from caveat.sim.marker import tag_image
from caveat.sim.scene import Scene
from caveat.sim.textures import MATERIALS, SIZE, texture

UAV_BODY = "uav"
CAGE_GEOM = "cage"
CAMERA = "front_camera"
CAGE_GROUP = 3


@dataclass(frozen=True)
class ModelHandles:
    """Ids of the named elements the simulator drives."""

    uav_body: int
    mocap: int
    cage_geom: int
    camera: int


def _add_materials(spec: mujoco.MjSpec, names: set[str]) -> None:
    for name in ("floor", "ceiling"):  # 2-D textures tiled per metre, for the floor/ceiling planes
        tex = spec.add_texture(name=f"tex2d_{name}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=SIZE, height=SIZE, nchannel=3)
        tex.data = texture(name).tobytes()
        rep = MATERIALS[name][1]
        mat = spec.add_material(name=f"plane_{name}", texrepeat=[rep, rep], texuniform=True, specular=0.1)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex2d_{name}"
    for name in sorted(names):
        # a cube texture (the same image on all six faces) maps without stretching on boxes
        img = np.concatenate([texture(name)] * 6, axis=0)
        tex = spec.add_texture(name=f"tex_{name}", type=mujoco.mjtTexture.mjTEXTURE_CUBE,
                               width=SIZE, height=6 * SIZE, nchannel=3)
        tex.data = img.tobytes()
        rep = MATERIALS[name][1]
        mat = spec.add_material(name=name, texrepeat=[rep, rep], texuniform=False, specular=0.1,
                                shininess=0.1)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex_{name}"


def build_spec(scene: Scene, cage_radius: float, camera: CameraConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = f"{scene.family}_{scene.seed}"
    spec.visual.global_.offwidth = max(camera.native_width, 640)
    spec.visual.global_.offheight = max(camera.native_height, 480)
    spec.visual.quality.offsamples = 0  # MSAA costs 2x on software GL
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    used = {b.material for b in scene.boxes} | {c.material for c in scene.cylinders} | {
        m.material for m in scene.meshes}
    unknown = used - set(MATERIALS)
    if unknown:
        raise ValueError(f"scene uses unknown materials {sorted(unknown)}")
    _add_materials(spec, used - {"floor", "ceiling"})
    wb = spec.worldbody
    box_t, cyl_t, mesh_t = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_MESH
    for i, b in enumerate(scene.boxes):
        if b.kind in ("floor", "ceiling") and b.yaw == 0.0:
            # a textured plane at the inner face renders the floor/ceiling with tiled detail; it
            # meets every ray inside the building exactly where the box face would
            flip = b.kind == "ceiling"
            z = b.center[2] + (-b.half[2] if flip else b.half[2])
            wb.add_geom(name=f"{b.kind}_{i}", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[b.half[0], b.half[1], 1.0],
                        pos=[b.center[0], b.center[1], z], quat=[0, 1, 0, 0] if flip else [1, 0, 0, 0],
                        material=f"plane_{b.kind}", contype=0, conaffinity=0)
            continue
        wb.add_geom(name=f"{b.kind}_{i}", type=box_t, size=list(b.half), pos=list(b.center),
                    quat=list(mat_to_quat(b.rot)), material=b.material, contype=0, conaffinity=0)
    for i, c in enumerate(scene.cylinders):
        wb.add_geom(name=f"{c.kind}_c{i}", type=cyl_t, size=[c.radius, c.half_length, 0.0], pos=list(c.center),
                    quat=list(mat_to_quat(c.rot)), material=c.material, contype=0, conaffinity=0)
    for i, m in enumerate(scene.meshes):
        mesh = spec.add_mesh(name=f"mesh_{i}")
        mesh.uservert = np.asarray(m.vertices, dtype=np.float32).ravel().tolist()
        mesh.userface = np.asarray(m.faces, dtype=np.int32).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # open meshes have no volume
        mesh.maxhullvert = 4  # the hull is never used; keep its computation trivial
        wb.add_geom(name=f"mesh_g{i}", type=mesh_t, meshname=f"mesh_{i}", material=m.material,
                    contype=0, conaffinity=0)
    for tag in sorted({m.tag_id for m in scene.markers}):
        img = tag_image(tag)
        tex = spec.add_texture(name=f"tex_tag{tag}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=img.shape[1], height=img.shape[0], nchannel=3)
        tex.data = img.tobytes()
        mat = spec.add_material(name=f"tag{tag}", texrepeat=[1, 1], texuniform=False, specular=0.0)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex_tag{tag}"
    for i, m in enumerate(scene.markers):  # a plane shows the tag once over its square, facing its normal
        wb.add_geom(name=f"marker_{i}", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[m.size / 2, m.size / 2, 0.1],
                    pos=list(m.center), quat=list(mat_to_quat(m.rot)), material=f"tag{m.tag_id}",
                    contype=0, conaffinity=0)
    lo, hi = scene.bounds
    center = 0.5 * (np.asarray(lo) + np.asarray(hi))
    wb.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[center[0], center[1], hi[2] + 5],
                 dir=[0.3, 0.2, -1.0], diffuse=[0.5, 0.5, 0.5], ambient=[0.1, 0.1, 0.1], castshadow=False)
    x, y, z, yaw = scene.start
    uav = wb.add_body(name=UAV_BODY, mocap=True, pos=[x, y, z], quat=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    uav.add_geom(name=CAGE_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cage_radius, 0, 0],
                 rgba=[0.9, 0.2, 0.2, 0.5], contype=0, conaffinity=0, group=CAGE_GROUP)
    # MuJoCo cameras look along their -z with +y up: x = -body y, y = body z looks along body +x
    uav.add_camera(name=CAMERA, pos=list(camera.mount), xyaxes=[0, -1, 0, 0, 0, 1], fovy=camera.fovy_deg)
    return spec


def build_model(scene: Scene, cage_radius: float, camera: CameraConfig) -> tuple[mujoco.MjModel, ModelHandles]:
    """Compile ``scene`` with the UAV; returns the model and the ids of the UAV's elements."""
    model = build_spec(scene, cage_radius, camera).compile()
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, UAV_BODY)
    handles = ModelHandles(
        uav_body=body,
        mocap=int(model.body_mocapid[body]),
        cage_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, CAGE_GEOM),
        camera=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA),
    )
    return model, handles
