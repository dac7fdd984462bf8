"""The MJCF model of the simulated plant, built with `mujoco.MjSpec` from the robot's URDF.

The plant is built from the same URDF as the supervisor's `RobotModel` (Pinocchio):

* only the joints of ``robot.joint_names`` move; every other URDF joint is frozen at its
  locked value (the joint is removed and its value baked into the child body's pose), and
  the URDF's mimic equalities go with it;
* one torque motor per joint, gear 1, in ``robot.joint_names`` order, **with no clamping at
  all** (no ctrlrange, no forcerange, the URDF effort limits are *not* turned into MuJoCo
  ``actuatorfrcrange``): the supervisor owns the torque limits, and a plant that clipped
  silently would hide a violation;
* **no contact forces and no joint-limit forces**: contacts and joint limits are disabled
  with MuJoCo's option flags and every geom has contype = conaffinity = 0. What keeps the
  arm away from obstacles and joint limits is the supervisor, and the plant must not help;
* the physical joint damping, Coulomb friction (MuJoCo ``frictionloss``) and armature are
  those of `PlantOptions`; the URDF's ``<dynamics damping friction>`` values are ignored
  (the supervisor's model knows damping through ``RobotModel(joint_damping=...)``: give both
  the same value for a matched model);
* link inertias are the URDF's (``inertiafromgeom`` false, as Pinocchio);
* obstacles are mocap bodies following ``motion.state(t)`` (display and logging only: they
  have no contact), plus a floor plane, a light and a fixed camera ``"overview"``;
* gravity (0, 0, −9.81) by default, the given timestep, the ``implicitfast`` integrator
  (joint damping is integrated implicitly, so it is stable at any value).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from invqp.sim.plants import headless  # noqa: F401  (first: MUJOCO_GL before mujoco loads)

# isort: split
import mujoco

from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import (
    Obstacle,
    Shape,
)
from invqp.robot.model import RobotModel
from invqp.sim.plants.options import PlantOptions, per_joint

Array = NDArray[np.float64]

log = logging.getLogger(__name__)

#: mesh file types MuJoCo reads natively
_MESH_TYPES = (".stl", ".obj", ".msh")
#: offscreen framebuffer size reserved in the model [px]
OFFSCREEN = (1920, 1080)
#: the name of the plant's fixed camera
CAMERA = "overview"
_OBSTACLE_RGBA = (0.85, 0.25, 0.2, 0.45)


def resolve_mesh_file(uri: str, urdf_dir: Path, package_dirs: Sequence[str | Path]) -> Path | None:
    """The file a URDF mesh URI points to, or None if it cannot be found.

    ``package://PKG/REST`` is looked up as DIR/PKG/REST and DIR/REST for every DIR of
    `package_dirs`, then, walking up from the URDF's directory, as A/REST for an ancestor A
    named PKG (the example-robot-data layout: share/example-robot-data/robots/...) and as
    A/PKG/REST. ``file://`` URIs and absolute paths are taken as they are; relative paths
    are relative to the URDF's directory.
    """
    if uri.startswith("package://"):
        pkg, _, rest = uri[len("package://") :].partition("/")
        candidates: list[Path] = []
        for d in package_dirs:
            candidates += [Path(d) / pkg / rest, Path(d) / rest]
        for a in (urdf_dir, *urdf_dir.parents):
            if a.name == pkg:
                candidates.append(a / rest)
            candidates.append(a / pkg / rest)
        return next((c.resolve() for c in candidates if c.is_file()), None)
    path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
    if not path.is_absolute():
        path = urdf_dir / path
    return path.resolve() if path.is_file() else None


def quat_of_matrix(R: Array) -> Array:
    """The unit quaternion (w, x, y, z) of a rotation matrix R (3, 3)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _quat_z_to(v: Array) -> Array:
    """The quaternion turning the z axis onto the direction v (3,)."""
    q = np.zeros(4)
    mujoco.mju_quatZ2Vec(q, np.asarray(v, dtype=float))
    return q


def _freeze_joint(joint: mujoco.MjsJoint, value: float) -> None:
    """Bake a 1-dof joint at `value` into its child body's pose (the joint is then deleted)."""
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    jpos = np.asarray(joint.pos, dtype=float)
    bquat = np.asarray(body.quat, dtype=float)
    bquat = bquat / np.linalg.norm(bquat)
    offset = np.zeros(3)  # in the body frame
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        qj = np.zeros(4)
        mujoco.mju_axisAngle2Quat(qj, axis, float(value) - float(joint.ref))
        rotated = np.zeros(3)
        mujoco.mju_rotVecQuat(rotated, jpos, qj)
        offset = jpos - rotated
        new_quat = np.zeros(4)
        mujoco.mju_mulQuat(new_quat, bquat, qj)
        body.quat = new_quat
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        offset = (float(value) - float(joint.ref)) * axis
    else:
        raise InvalidInput(f"locked_joints.{joint.name}", value, "a hinge or slide joint")
    shift = np.zeros(3)
    mujoco.mju_rotVecQuat(shift, offset, bquat)
    body.pos = np.asarray(body.pos, dtype=float) + shift


def _add_obstacle_geom(spec: mujoco.MjSpec, body: mujoco.MjsBody, name: str, shape: Shape) -> None:
    """A contact-free geom of `shape` in the obstacle body (halfspace: a large slab)."""
    common = {"name": name, "contype": 0, "conaffinity": 0, "rgba": _OBSTACLE_RGBA, "group": 2}
    geom = shape.mjcf_geom()  # `Shape.mjcf_geom`: type, size, placement, mesh vertices
    if geom is None:
        raise InvalidInput(f"obstacles.{name}.shape", type(shape).__name__, "a known shape")
    extra: dict = {"size": geom.size} if geom.size else {}
    if geom.pos is not None:
        extra["pos"] = geom.pos
    if geom.normal is not None:
        extra["quat"] = _quat_z_to(geom.normal).tolist()
    if geom.vertices is not None:
        mesh = spec.add_mesh(name=name)
        mesh.uservert = np.asarray(geom.vertices, dtype=float).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        extra["meshname"] = name
    body.add_geom(type=getattr(mujoco.mjtGeom, f"mjGEOM_{geom.type.upper()}"), **extra, **common)


def build_spec(
    robot: RobotModel,
    obstacles: Sequence[Obstacle],
    options: PlantOptions,
    timestep: float,
    locked: Mapping[str, float],
) -> mujoco.MjSpec:
    """The MJCF model of the plant (uncompiled): the arm of `robot`, `obstacles` as mocap
    bodies, a floor, a light and the camera ``"overview"`` (see the module's docstring).

    Args:
        robot: the supervisor's model; its URDF, package dirs and joints define the plant.
        obstacles: obstacles with unique names, each a contact-free mocap body.
        options: the joints' damping, friction and armature and the gravity of the plant.
        timestep: the MuJoCo step [s].
        locked: values [rad or m] of the URDF joints that are not in ``robot.joint_names``
            (a joint missing from it is frozen at 0).
    """
    opts, n = options, robot.n
    damping = per_joint(opts.joint_damping, n, "joint_damping")
    friction = per_joint(opts.joint_friction, n, "joint_friction")
    armature = per_joint(opts.armature, n, "armature")
    urdf = Path(robot.urdf_path).resolve()
    spec = mujoco.MjSpec.from_file(str(urdf))
    # the URDF's own discardvisual was applied while parsing; from here on, geoms with
    # contype 0 (all of ours) must survive compilation
    spec.compiler.discardvisual = False
    spec.compiler.fusestatic = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.strippath = False
    resolve_meshes(spec, urdf, robot.package_dirs)

    wanted = list(robot.joint_names)
    present = {j.name for j in spec.joints}
    for name in wanted:
        if name not in present:
            raise UnknownName("joint (in the URDF as MuJoCo reads it)", name, sorted(present))
    removed = set()
    for joint in list(spec.joints):
        if joint.name in wanted:
            continue
        value = float(locked.get(joint.name, 0.0))
        if joint.name not in locked:
            log.info("joint %s is not in the model: frozen at 0 in the plant", joint.name)
        _freeze_joint(joint, value)
        removed.add(joint.name)
        spec.delete(joint)
    for eq in list(spec.equalities):  # URDF mimic joints
        if eq.name1 in removed or eq.name2 in removed:
            spec.delete(eq)
    for i, name in enumerate(wanted):
        joint = spec.joint(name)
        if joint.type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            raise InvalidInput(f"joint {name}", str(joint.type), "a revolute/prismatic joint")
        # mujoco 4: damping and stiffness are polynomials [linear, quadratic, cubic]
        joint.damping = [float(damping[i]), 0.0, 0.0]
        joint.stiffness = [0.0, 0.0, 0.0]
        joint.frictionloss = float(friction[i])
        joint.armature = float(armature[i])
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        spec.add_actuator(
            name=f"motor:{name}",
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gear=[1.0, 0, 0, 0, 0, 0],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
            forcelimited=mujoco.mjtLimited.mjLIMITED_FALSE,
        )
    for geom in spec.geoms:  # robot geoms: display only
        geom.contype = 0
        geom.conaffinity = 0

    opt = spec.option
    opt.timestep = timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.gravity = np.asarray(opts.gravity, dtype=float)
    # no contacts, no joint limits, and no silent reset of a diverging simulation
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(
        mujoco.mjtDisableBit.mjDSBL_LIMIT
    )
    spec.visual.global_.offwidth, spec.visual.global_.offheight = OFFSCREEN

    world = spec.worldbody
    for obs in obstacles:
        pos = np.asarray(obs.motion.state(0.0).position, dtype=float)
        body = world.add_body(
            name=f"obstacle:{obs.name}",
            mocap=True,
            pos=pos.tolist(),
            quat=quat_of_matrix(obs.rotation).tolist(),
        )
        _add_obstacle_geom(spec, body, f"obstacle:{obs.name}", obs.shape)
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3.0, 3.0, 0.05],
        rgba=[0.75, 0.75, 0.72, 1.0],
        contype=0,
        conaffinity=0,
        group=2,
    )
    world.add_light(name="key", pos=[1.0, -1.0, 3.0], dir=[-0.3, 0.3, -1.0], castshadow=False)
    world.add_camera(name=CAMERA, pos=[2.0, -2.0, 1.5])  # aimed by camera.aim_camera
    return spec


def resolve_meshes(spec: mujoco.MjSpec, urdf: Path, package_dirs: Sequence[str | Path]) -> None:
    """Absolute mesh paths; meshes MuJoCo cannot read or find are dropped (display only)."""
    dropped: dict[str, str] = {}
    for mesh in list(spec.meshes):
        path = resolve_mesh_file(mesh.file, urdf.parent, package_dirs)
        if path is None:
            dropped[mesh.name] = f"{mesh.file} not found"
        elif path.suffix.lower() not in _MESH_TYPES:
            dropped[mesh.name] = f"{path.suffix} files are not read by MuJoCo"
        else:
            mesh.file = str(path)
            continue
        spec.delete(mesh)
    if dropped:
        for geom in list(spec.geoms):
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH and geom.meshname in dropped:
                spec.delete(geom)
        log.warning(
            "plant: %d mesh(es) left out of the display (dynamics use the URDF inertials): %s",
            len(dropped),
            "; ".join(f"{k}: {v}" for k, v in dropped.items()),
        )
