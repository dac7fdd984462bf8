"""The simulated plant: a torque-controlled arm in MuJoCo, with moving obstacles.

The plant is the "real robot" the supervisor acts on. It is built from the same URDF as the
supervisor's `RobotModel` (Pinocchio), with `mujoco.MjSpec`:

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
* link inertias are the URDF's (``inertiafromgeom`` false, as Pinocchio), optionally scaled
  by ``mass_scale`` to create a model mismatch;
* obstacles are mocap bodies following ``motion.state(t)`` (display and logging only: they
  have no contact), plus a floor plane, a light and a fixed camera ``"overview"``;
* gravity (0, 0, −9.81) by default, timestep 1 / (control_rate · physics_substeps), the
  ``implicitfast`` integrator (joint damping is integrated implicitly, so it is stable at
  any value).

Torque inside a control cycle: MuJoCo holds ``ctrl`` constant over each physics step. For
the augmented supervisor the commanded torque is a ramp τ(t) = τ_c + (t − t_k) τ̇_c; the
plant sets ``ctrl`` of each substep to the ramp's value at the substep *midpoint*, which is
the exact mean of the ramp over that substep (the impulse delivered is exact; the residual
error is second order in the substep). With τ̇_c = 0 (or None) the torque is held.

Headless rendering: if neither ``MUJOCO_GL`` nor ``DISPLAY`` is set when this module is
imported first (before anything else imports mujoco), ``MUJOCO_GL=egl`` is chosen, because
MuJoCo reads that variable once, at import. `MujocoPlant.render` returns None with a logged
reason (never raises) when no GL context can be made.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

if (
    sys.platform.startswith("linux")
    and "mujoco" not in sys.modules
    and not os.environ.get("MUJOCO_GL")
    and not os.environ.get("DISPLAY")
):
    os.environ["MUJOCO_GL"] = "egl"

import mujoco  # noqa: E402

from invqp.estimation.sensing import substep_torques  # noqa: E402
from invqp.exceptions import InvalidInput, UnknownName  # noqa: E402
from invqp.geometry.obstacle_table import ObstacleTable
from invqp.geometry.shapes import (  # noqa: E402
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Obstacle,
    Shape,
    Sphere,
)
from invqp.robot.model import RobotModel  # noqa: E402
from invqp.sim.plants.sensors import JointSensor  # noqa: E402

Array = NDArray[np.float64]

log = logging.getLogger(__name__)

#: mesh file types MuJoCo reads natively
_MESH_TYPES = (".stl", ".obj", ".msh")
#: offscreen framebuffer size reserved in the model [px]
_OFFSCREEN = (1920, 1080)
_CAMERA = "overview"
_OBSTACLE_RGBA = (0.85, 0.25, 0.2, 0.45)
_KINEMATICS_TOL = 1e-8  # [m] plant vs model body positions at build time


@dataclass
class PlantOptions:
    """Physics and sensing of the plant (defaults: an ideal, matched plant).

    Attributes:
        physics_substeps: MuJoCo steps per control cycle.
        joint_damping: physical viscous joint damping [Nms/rad], scalar or one per joint
            (MuJoCo joint damping, integrated implicitly).
        joint_friction: Coulomb joint friction [Nm], scalar or per joint (MuJoCo frictionloss).
        armature: rotor inertia added to the diagonal of M [kg m²], scalar or per joint.
        position_noise: standard deviation of Gaussian noise on the measured q [rad].
        velocity_from_positions: q̇ is estimated as the finite difference of consecutive
            measured q (noise included) instead of the true q̇.
        velocity_filter: time constant of a first-order low-pass on the estimated q̇ [s]
            (0: no filter); discretised exactly for a signal held over the cycle.
        delay_cycles: measurements are returned this many control cycles late.
        mass_scale: plant link masses and inertias are scaled by this factor (a model
            mismatch against the supervisor's RobotModel: M and g scale by it exactly).
        seed: seed of the measurement noise (re-applied at each reset).
        gravity: gravity vector of the plant [m/s²].
    """

    physics_substeps: int = 4
    joint_damping: float | Sequence[float] = 0.0
    joint_friction: float | Sequence[float] = 0.0
    armature: float | Sequence[float] = 0.0
    position_noise: float = 0.0
    velocity_from_positions: bool = False
    velocity_filter: float = 0.0
    delay_cycles: int = 0
    mass_scale: float = 1.0
    seed: int = 0
    gravity: Sequence[float] = (0.0, 0.0, -9.81)


# -- helpers ---------------------------------------------------------------------------------


def _per_joint(value: float | Sequence[float], n: int, what: str) -> Array:
    """A value >= 0 per joint from a scalar or a sequence of n, or InvalidInput."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.isfinite(arr).all() or np.any(arr < 0):
        raise InvalidInput(what, value, f"a value >= 0 or {n} of them")
    return arr


def _check_options(o: PlantOptions) -> None:
    if int(o.physics_substeps) != o.physics_substeps or o.physics_substeps < 1:
        raise InvalidInput("physics_substeps", o.physics_substeps, "an integer >= 1")
    if int(o.delay_cycles) != o.delay_cycles or o.delay_cycles < 0:
        raise InvalidInput("delay_cycles", o.delay_cycles, "an integer >= 0")
    for name in ("position_noise", "velocity_filter"):
        v = float(getattr(o, name))
        if not np.isfinite(v) or v < 0:
            raise InvalidInput(name, v, "a finite value >= 0")
    if not np.isfinite(o.mass_scale) or o.mass_scale <= 0:
        raise InvalidInput("mass_scale", o.mass_scale, "a finite value > 0")
    g = np.asarray(o.gravity, dtype=float)
    if g.shape != (3,) or not np.isfinite(g).all():
        raise InvalidInput("gravity", o.gravity, "three finite numbers")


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


def _quat_of_matrix(R: Array) -> Array:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _quat_z_to(v: Array) -> Array:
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
    G = mujoco.mjtGeom
    if isinstance(shape, Sphere):
        body.add_geom(type=G.mjGEOM_SPHERE, size=[shape.radius, 0, 0], **common)
    elif isinstance(shape, Capsule):
        body.add_geom(type=G.mjGEOM_CAPSULE, size=[shape.radius, shape.length / 2, 0], **common)
    elif isinstance(shape, Cylinder):
        body.add_geom(type=G.mjGEOM_CYLINDER, size=[shape.radius, shape.length / 2, 0], **common)
    elif isinstance(shape, Box):
        body.add_geom(type=G.mjGEOM_BOX, size=list(map(float, shape.half)), **common)
    elif isinstance(shape, ConvexMesh):
        mesh = spec.add_mesh(name=name)
        mesh.uservert = np.asarray(shape.vertices, dtype=float).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        body.add_geom(type=G.mjGEOM_MESH, meshname=name, **common)
    elif isinstance(shape, HalfSpace):
        # {x : n·x <= offset}: a 4 m x 4 m x 0.5 m slab whose top face is the boundary
        n, half = shape.unit_normal, np.array([2.0, 2.0, 0.25])
        body.add_geom(
            type=G.mjGEOM_BOX,
            size=half.tolist(),
            pos=((float(shape.offset) - half[2]) * n).tolist(),
            quat=_quat_z_to(n).tolist(),
            **common,
        )
    else:
        raise InvalidInput(f"obstacles.{name}.shape", type(shape).__name__, "a known shape")


# -- the plant -------------------------------------------------------------------------------


class MujocoPlant:
    """The arm of `robot` simulated in MuJoCo, driven by joint torques each control cycle.

    Args:
        robot: the supervisor's model; its URDF, package dirs and joints define the plant.
        obstacles: obstacles shown as contact-free mocap bodies following their motion.
        control_rate: control (supervisor) rate [Hz].
        q0: initial joint positions (n,) [rad], in ``robot.joint_names`` order.
        options: physics and sensing options (default `PlantOptions()`).
        dq0: initial joint velocities (n,) [rad/s] (default zero).
        locked_joints: values [rad or m] of the URDF joints that are not in
            ``robot.joint_names``; default: ``robot.locked_joints`` if the model has that
            attribute, else 0. The plant's kinematics are checked against the model's at
            build time, so a wrong value is an error, not a silent mismatch.

    All arrays in and out are in ``robot.joint_names`` order.
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[Obstacle],
        control_rate: float,
        q0: NDArray,
        options: PlantOptions | None = None,
        dq0: NDArray | None = None,
        locked_joints: Mapping[str, float] | None = None,
    ) -> None:
        self.robot = robot
        self.options = opts = options if options is not None else PlantOptions()
        _check_options(opts)
        rate = float(control_rate)
        if not np.isfinite(rate) or rate <= 0:
            raise InvalidInput("control_rate", control_rate, "a finite rate > 0 [Hz]")
        self.control_rate = rate
        self.control_period = 1.0 / rate
        self.substeps = int(opts.physics_substeps)
        self.timestep = 1.0 / (rate * self.substeps)
        self.obstacles = list(obstacles)
        self._obstacle_table = ObstacleTable(self.obstacles)
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise InvalidInput("obstacles", names, "unique obstacle names")
        n = robot.n
        self.n = n
        self._damping = _per_joint(opts.joint_damping, n, "joint_damping")
        self._friction = _per_joint(opts.joint_friction, n, "joint_friction")
        self._armature = _per_joint(opts.armature, n, "armature")
        locked = dict(getattr(robot, "locked_joints", None) or {})
        locked.update(locked_joints or {})

        spec = self._build_spec(locked)
        self.spec = spec
        try:
            model = spec.compile()
        except Exception as exc:  # mujoco.FatalError / ValueError with MuJoCo's message
            raise InvalidInput(
                "urdf", str(robot.urdf_path), f"a model MuJoCo compiles ({exc})"
            ) from exc
        self._model = model
        self._data = mujoco.MjData(model)
        self._scratch = mujoco.MjData(model)
        mobj = mujoco.mjtObj
        jids = [mujoco.mj_name2id(model, mobj.mjOBJ_JOINT, j) for j in robot.joint_names]
        self._qidx = np.array([model.jnt_qposadr[j] for j in jids], dtype=int)
        self._didx = np.array([model.jnt_dofadr[j] for j in jids], dtype=int)
        self._mocap = np.array(
            [
                model.body_mocapid[mujoco.mj_name2id(model, mobj.mjOBJ_BODY, f"obstacle:{nm}")]
                for nm in names
            ],
            dtype=int,
        )
        if opts.mass_scale != 1.0:
            model.body_mass[:] *= opts.mass_scale
            model.body_inertia[:] *= opts.mass_scale
            mujoco.mj_setConst(model, self._data)
        q_init = robot.check_configuration(q0, "q0")
        self._check_kinematics(q_init, locked)
        self._place_camera(q_init)
        self._renderer: mujoco.Renderer | None = None
        self._renderer_size: tuple[int, int] | None = None
        #: why the last render returned None ("" after a successful render)
        self.render_error = ""
        self.applied_ctrl = np.zeros((self.substeps, n))
        self.reset(q_init, dq0)

    # -- building --------------------------------------------------------------------------
    def _build_spec(self, locked: dict[str, float]) -> mujoco.MjSpec:
        robot, opts = self.robot, self.options
        urdf = Path(robot.urdf_path).resolve()
        spec = mujoco.MjSpec.from_file(str(urdf))
        # the URDF's own discardvisual was applied while parsing; from here on, geoms with
        # contype 0 (all of ours) must survive compilation
        spec.compiler.discardvisual = False
        spec.compiler.fusestatic = False
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        spec.strippath = False
        self._resolve_meshes(spec, urdf)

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
            joint.damping = [float(self._damping[i]), 0.0, 0.0]
            joint.stiffness = [0.0, 0.0, 0.0]
            joint.frictionloss = float(self._friction[i])
            joint.armature = float(self._armature[i])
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
        opt.timestep = self.timestep
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        opt.gravity = np.asarray(opts.gravity, dtype=float)
        # no contacts, no joint limits, and no silent reset of a diverging simulation
        opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(
            mujoco.mjtDisableBit.mjDSBL_LIMIT
        )
        spec.visual.global_.offwidth, spec.visual.global_.offheight = _OFFSCREEN

        world = spec.worldbody
        for obs in self.obstacles:
            pos = np.asarray(obs.motion.state(0.0).position, dtype=float)
            body = world.add_body(
                name=f"obstacle:{obs.name}",
                mocap=True,
                pos=pos.tolist(),
                quat=_quat_of_matrix(obs.rotation).tolist(),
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
        world.add_camera(name=_CAMERA, pos=[2.0, -2.0, 1.5])  # aimed in _place_camera
        return spec

    def _resolve_meshes(self, spec: mujoco.MjSpec, urdf: Path) -> None:
        """Absolute mesh paths; meshes MuJoCo cannot read or find are dropped (display only)."""
        dropped: dict[str, str] = {}
        for mesh in list(spec.meshes):
            path = resolve_mesh_file(mesh.file, urdf.parent, self.robot.package_dirs)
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

    def _check_kinematics(self, q: Array, locked: Mapping[str, float]) -> None:
        """Every plant body that is a model frame sits where the model puts it, at q."""
        m, d = self._model, self._scratch
        d.qpos[self._qidx] = q
        mujoco.mj_kinematics(m, d)
        worst, where = 0.0, ""
        for b in range(1, m.nbody):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            if not name or m.body_mocapid[b] >= 0 or not self.robot.model.existFrame(name):
                continue
            pos, rot = self.robot.frame_placement(q, name)
            err = max(
                float(np.abs(pos - d.xpos[b]).max()),
                float(np.abs(rot - d.xmat[b].reshape(3, 3)).max()),
            )
            if err > worst:
                worst, where = err, name
        if worst > _KINEMATICS_TOL:
            raise InvalidInput(
                "locked_joints",
                dict(locked),
                f"the values the RobotModel was built with: plant and model disagree on the "
                f"pose of {where} by {worst:.3g} (pass MujocoPlant(locked_joints=...))",
            )

    def _place_camera(self, q: Array) -> None:
        """Aim the fixed camera at the arm's bounding box at q, from the front-right."""
        m, d = self._model, self._scratch
        d.qpos[self._qidx] = q
        mujoco.mj_kinematics(m, d)
        bodies = [b for b in range(1, m.nbody) if m.body_mocapid[b] < 0]
        pts = d.xpos[bodies] if bodies else np.zeros((1, 3))
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radius = max(0.4, float(np.linalg.norm(pts - center, axis=1).max()))
        z = np.array([1.0, -1.3, 0.8])
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 0.0, 1.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, _CAMERA)
        m.cam_pos[cid] = center + 4.0 * radius * z
        m.cam_quat[cid] = _quat_of_matrix(np.column_stack([x, y, z]))

    # -- state -----------------------------------------------------------------------------
    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data of the simulation (consistent with the current state)."""
        return self._data

    @property
    def time(self) -> float:
        """Current simulated time [s] (a whole number of control cycles)."""
        return self._cycle * self.control_period

    def reset(self, q0: NDArray, dq0: NDArray | None = None) -> None:
        """Back to t = 0 at (q0, q̇0) [rad, rad/s]; measurement noise re-seeded."""
        q = self.robot.check_configuration(q0, "q0")
        dq = np.zeros(self.n) if dq0 is None else self.robot.check_configuration(dq0, "dq0")
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qidx] = q
        d.qvel[self._didx] = dq
        self._cycle = 0
        d.time = 0.0
        self._set_mocap(0.0)
        mujoco.mj_forward(m, d)
        o = self.options
        self.sensor = JointSensor(
            self.n,
            self.control_period,
            o.position_noise,
            o.velocity_from_positions,
            o.velocity_filter,
            o.delay_cycles,
            o.seed,
        )
        self._sample()
        self.applied_ctrl[:] = 0.0

    def true_state(self) -> tuple[float, Array, Array]:
        """(t [s], q [rad], q̇ [rad/s]) of the plant, exact and current (copies)."""
        d = self._data
        return self.time, d.qpos[self._qidx].copy(), d.qvel[self._didx].copy()

    def measure(self) -> tuple[float, Array, Array]:
        """(t, q, q̇) as the controller sees them at the current time t [s].

        q carries Gaussian noise, q̇ is the true one or the finite difference of the measured
        q, optionally low-pass filtered, and both are those sampled ``delay_cycles`` cycles
        before t (t itself is the controller's clock, not delayed). Before ``delay_cycles``
        cycles have run, the first sample is repeated.
        """
        q, dq = self.sensor.read()
        return self.time, q, dq

    def _sample(self) -> None:
        d = self._data
        self.sensor.sample(d.qpos[self._qidx], d.qvel[self._didx])

    def _set_mocap(self, t: float) -> None:
        """Move the obstacles' mocap bodies to their positions at t [s] (batched)."""
        if len(self._mocap):
            self._data.mocap_pos[self._mocap] = self._obstacle_table.at(t).jets[:, 0]

    # -- stepping --------------------------------------------------------------------------
    def apply(
        self,
        tau_c: NDArray,
        tau_rate: NDArray | None = None,
        coefficients: NDArray | None = None,
    ) -> None:
        """Run one control cycle from t_k to t_k + 1/control_rate under torque τ_c [Nm].

        With `tau_rate` τ̇_c [Nm/s] the torque is the ramp τ_c + (t − t_k) τ̇_c; with
        `coefficients` c (m, n) [Nm/sʲ] (`StepReport.torque_coefficients`, whose first row is
        τ_c) it is the polynomial Σ_j c_j (t − t_k)ʲ/j! and `tau_rate` is ignored. Each of the
        ``physics_substeps`` MuJoCo steps holds the torque's exact mean over the substep (for
        a ramp, its midpoint value; recorded in `applied_ctrl`). Obstacles are moved to
        motion.state(t) at the start of every substep and to the end time after the last
        one; the data is then made consistent (mj_forward) and a new measurement is sampled.
        """
        torques = substep_torques(
            tau_c, tau_rate, coefficients, self.n, self.control_period, self.substeps
        )
        m, d, h = self._model, self._data, self.timestep
        t0 = self.time
        for i in range(self.substeps):
            d.ctrl[:] = torques[i]
            self.applied_ctrl[i] = d.ctrl
            self._set_mocap(t0 + i * h)
            mujoco.mj_step(m, d)
        self._cycle += 1
        d.time = self.time
        self._set_mocap(self.time)
        mujoco.mj_forward(m, d)
        self._sample()

    # -- queries ---------------------------------------------------------------------------
    def _at(self, q: NDArray) -> mujoco.MjData:
        d = self._scratch
        d.qpos[self._qidx] = self.robot.check_configuration(q)
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(self._model, d)
        return d

    def mass_matrix(self, q: NDArray) -> Array:
        """The plant's M(q) (n, n) [kg m²], armature included (does not touch the simulation)."""
        d = self._at(q)
        M = np.zeros((self._model.nv, self._model.nv))
        mujoco.mj_fullM(self._model, d, M)
        return M[np.ix_(self._didx, self._didx)]

    def gravity(self, q: NDArray) -> Array:
        """The plant's g(q) (n,) [Nm]: MuJoCo's qfrc_bias at zero velocity."""
        return self._at(q).qfrc_bias[self._didx].copy()

    def frame_position(self, body_name: str) -> Array:
        """World position (3,) [m] of a MuJoCo body (e.g. "lwr_link_7") at the current state."""
        bid = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if bid < 0:
            names = [
                mujoco.mj_id2name(self._model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
                for b in range(self._model.nbody)
            ]
            raise UnknownName("body", body_name, names)
        return self._data.xpos[bid].copy()

    def render(
        self, width: int = 640, height: int = 480, camera: str = _CAMERA
    ) -> NDArray[np.uint8] | None:
        """An RGB image (height, width, 3) uint8 of the current state, or None.

        None (with the reason logged once and kept in `render_error`) when no OpenGL context
        can be created — run with MUJOCO_GL=egl or MUJOCO_GL=osmesa and the matching system
        library — or when the size exceeds the reserved offscreen buffer. Never raises.
        """
        gl = os.environ.get("MUJOCO_GL", "").lower()
        if (
            sys.platform.startswith("linux")
            and gl in ("", "glfw", "glx")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        ):
            return self._no_image(
                f"no display and MUJOCO_GL={gl!r} when mujoco was imported; offscreen "
                "rendering needs MUJOCO_GL=egl (libegl1, libgl1-mesa-dri) or MUJOCO_GL=osmesa "
                "(libosmesa6) set before mujoco is imported"
            )
        try:
            w, h = int(width), int(height)
            if not (0 < w <= _OFFSCREEN[0] and 0 < h <= _OFFSCREEN[1]):
                return self._no_image(f"size {w}x{h} outside 1..{_OFFSCREEN[0]}x{_OFFSCREEN[1]}")
            if self._renderer is None or self._renderer_size != (w, h):
                self.close()
                self._renderer = mujoco.Renderer(self._model, height=h, width=w)
                self._renderer_size = (w, h)
            self._renderer.update_scene(self._data, camera=camera)
            image = np.asarray(self._renderer.render(), dtype=np.uint8).copy()
        except Exception as exc:  # no GL context, bad camera, ...
            return self._no_image(
                f"{type(exc).__name__}: {exc} (MUJOCO_GL={gl!r}; offscreen rendering needs "
                "MUJOCO_GL=egl with libegl1/libgl1-mesa-dri or MUJOCO_GL=osmesa with libosmesa6, "
                "set before mujoco is imported)"
            )
        self.render_error = ""
        return image

    def _no_image(self, reason: str) -> NDArray[np.uint8] | None:
        """Log (once per distinct reason) and keep why there is no image; None."""
        if reason != self.render_error:
            log.warning("plant.render: no image: %s", reason)
        self.render_error = reason
        return None

    def close(self) -> None:
        """Free the renderer's GL context (if any)."""
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception as exc:  # pragma: no cover - GL teardown
                log.debug("renderer close failed: %s", exc)
            self._renderer, self._renderer_size = None, None
