"""RobotModel: a Pinocchio model (and optionally Coal collision geometry) from a URDF,
from Pinocchio objects or from an arm of example-robot-data.

The supervisor needs, each cycle, the dynamics of (1)

    M(q) q̈ + C(q, q̇) q̇ + g(q) = τ_c

in the form q̈ = M⁻¹ τ_c + q̈₀ (non-augmented) and, for the augmented supervisor of degree
v = 1, the joint jerk q⃛ = M⁻¹ τ̇_c + (∂q̈/∂q) q̇ + (∂q̈/∂q̇) q̈ from Pinocchio's ABA
derivatives, plus the kinematics of the frames that carry constraints (see `kinematics.py`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput, UnknownName
from invqp.robot.catalog import ROBOTS, UNSUPPORTED
from invqp.robot.checks import gains
from invqp.robot.dynamics import FULL_MATRICES, Dynamics, symmetrised
from invqp.robot.frames import FrameTable
from invqp.robot.packages import resolve_package_uri

Array = NDArray[np.float64]


class RobotModel:
    """A fixed-base robot on Pinocchio (dynamics) and Coal (geometry).

    Build it from a URDF (``RobotModel(path)``, the same as `RobotModel.from_urdf`), from
    Pinocchio objects (`RobotModel.from_pinocchio`: a ``pin.Model`` or a
    ``pin.RobotWrapper``) or from the name of an arm of example-robot-data
    (`RobotModel.from_example_robot_data`).

    Args:
        urdf: path of the URDF file, or a ``package://PKG/REST`` URI (looked up in
            `package_dirs`, then in the installed robot descriptions, `package_roots`).
        package_dirs: extra roots where ``package://`` URIs are looked up.
        locked_joints: joints frozen out of the model, name → value [rad or m].
        collision: also load the URDF's collision geometry as a Coal geometry model.
        gravity: gravity vector in the world frame [m/s²].
        joint_damping: viscous joint friction D [Nms/rad] known to the model, scalar or one
            per joint: (1) becomes M q̈ + C q̇ + g + D q̇ = τ_c. 0 by default.

    Only robots whose configuration space is a vector space (revolute/prismatic joints,
    nq == nv) are supported: that is every arm the supervisor is meant for.
    """

    def __init__(
        self,
        urdf: str | Path,
        package_dirs: Sequence[str | Path] = (),
        locked_joints: Mapping[str, float] | None = None,
        collision: bool = False,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        joint_damping: float | Sequence[float] = 0.0,
    ) -> None:
        self.package_dirs = [str(p) for p in package_dirs]
        if str(urdf).startswith("package://"):
            found = resolve_package_uri(str(urdf), self.package_dirs)
            if found is None:
                raise InvalidInput(
                    "urdf", str(urdf), "a package:// URI of an installed robot description"
                )
            urdf = found
        urdf = Path(urdf)
        if not urdf.is_file():
            raise InvalidInput("urdf", str(urdf), "an existing URDF file")
        full = pin.buildModelFromUrdf(str(urdf))
        geom = None
        if collision:
            geom = pin.buildGeomFromUrdf(
                full, str(urdf), pin.GeometryType.COLLISION, package_dirs=self.package_dirs
            )
        self._setup(full, geom, urdf, "urdf", locked_joints, gravity, joint_damping)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        package_dirs: Sequence[str | Path] = (),
        locked_joints: Mapping[str, float] | None = None,
        collision: bool = False,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        joint_damping: float | Sequence[float] = 0.0,
    ) -> RobotModel:
        """The robot of a URDF file (or ``package://`` URI): the same as ``RobotModel(path,
        ...)``, whose arguments these are."""
        return cls(path, package_dirs, locked_joints, collision, gravity, joint_damping)

    @classmethod
    def from_pinocchio(
        cls,
        model: pin.Model | pin.RobotWrapper,
        geometry_model: pin.GeometryModel | None = None,
        locked_joints: Mapping[str, float] | None = None,
        gravity: Sequence[float] | None = None,
        joint_damping: float | Sequence[float] = 0.0,
    ) -> RobotModel:
        """The robot of Pinocchio objects (copied: later changes to them do not reach it).

        Args:
            model: a ``pin.Model`` (e.g. from ``pin.buildModelFromUrdf`` or
                ``pin.buildModelFromMJCF``), or a ``pin.RobotWrapper`` (its model and,
                unless `geometry_model` is given, its collision model).
            geometry_model: its collision geometry (a ``pin.GeometryModel``), or None.
            locked_joints: joints frozen out of the model, name → value [rad or m].
            gravity: gravity vector in the world frame [m/s²]; None keeps the model's.
            joint_damping: viscous joint friction D [Nms/rad], scalar or one per joint.

        Such a robot has no URDF: the supervisor runs on it, but the MuJoCo plant and
        `scaled_masses`, which read the robot description, refuse it (`urdf_path`).
        """
        if isinstance(model, pin.RobotWrapper):
            if geometry_model is None:
                geometry_model = model.collision_model
            model = model.model
        if not isinstance(model, pin.Model):
            raise InvalidInput(
                "model", type(model).__name__, "a pinocchio.Model or pinocchio.RobotWrapper"
            )
        if geometry_model is not None and not isinstance(geometry_model, pin.GeometryModel):
            raise InvalidInput(
                "geometry_model", type(geometry_model).__name__, "None or a pinocchio.GeometryModel"
            )
        full = model.copy()
        geom = None if geometry_model is None else geometry_model.copy()
        robot = cls.__new__(cls)
        robot.package_dirs = []
        g = tuple(full.gravity.linear) if gravity is None else gravity
        robot._setup(full, geom, None, "pinocchio", locked_joints, g, joint_damping)
        return robot

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        locked_joints: Mapping[str, float] | None = None,
        collision: bool = False,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        joint_damping: float | Sequence[float] = 0.0,
    ) -> RobotModel:
        """An arm of example-robot-data by its short name (``"ur10"``, ``"panda"``, ...; the
        arms of `invqp.robot.catalog.ROBOTS`), from the URDF the installed
        package ships (so the MuJoCo plant can simulate it).

        Args:
            name: the arm's name.
            locked_joints: joints frozen out of the model [rad or m]; None: the arm's
                default (Panda's fingers, SO-101's gripper at 0).
            collision, gravity, joint_damping: as `RobotModel`.

        Raises:
            InvalidInput: unknown or unsupported name (with the reason), or the package is
                not installed.
        """
        if name not in ROBOTS:
            why = f" ({name}: {UNSUPPORTED[name]})" if name in UNSUPPORTED else ""
            raise InvalidInput("name", name, f"one of {', '.join(ROBOTS)}{why}")
        spec = ROBOTS[name]
        locked = spec.locked_joints if locked_joints is None else locked_joints
        return cls(spec.urdf_path(), (), locked, collision, gravity, joint_damping)

    def _setup(
        self,
        full: pin.Model,
        geom: pin.GeometryModel | None,
        urdf: Path | None,
        source: str,
        locked_joints: Mapping[str, float] | None,
        gravity: Sequence[float],
        joint_damping: float | Sequence[float],
    ) -> None:
        """Lock joints, check nq == nv, set gravity [m/s²] and everything derived from the
        (owned) Pinocchio model `full`; `source` names the origin in error messages."""
        self._urdf_path = urdf
        #: where the model came from: "urdf" (a URDF file) or "pinocchio" (from_pinocchio)
        self.source = source
        what = "urdf" if urdf is not None else "model"
        shown = str(urdf) if urdf is not None else f"a pinocchio.Model named {full.name!r}"
        self.locked_joints = {k: float(v) for k, v in (locked_joints or {}).items()}
        if self.locked_joints:
            names = [full.names[i] for i in range(1, full.njoints)]
            q_ref = pin.neutral(full)
            ids = []
            for name, value in self.locked_joints.items():
                if not full.existJointName(name):
                    raise UnknownName("joint", name, names)
                jid = full.getJointId(name)
                joint = full.joints[jid]
                if joint.nq != 1:
                    raise InvalidInput(f"locked_joints.{name}", value, "a 1-dof joint")
                q_ref[joint.idx_q] = value
                ids.append(jid)
            if geom is not None:
                full, geom = pin.buildReducedModel(full, geom, ids, q_ref)
            else:
                full = pin.buildReducedModel(full, ids, q_ref)
        if full.nq != full.nv:
            raise InvalidInput(what, shown, "a robot with nq == nv (no free-flyer or SO(2) joint)")
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.isfinite(g).all():
            raise InvalidInput("gravity", gravity, "a finite 3-vector [m/s²]")
        full.gravity.linear = g
        self.model: pin.Model = full
        self.geometry: pin.GeometryModel | None = geom
        self.data: pin.Data = full.createData()
        self.n: int = full.nv
        self.joint_names: list[str] = [full.names[i] for i in range(1, full.njoints)]
        self.lower = np.array(full.lowerPositionLimit, dtype=float)
        self.upper = np.array(full.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(full.velocityLimit, dtype=float)
        self.effort_limit = np.array(full.effortLimit, dtype=float)
        self._zeros = np.zeros(self.n)
        self.joint_damping = gains(joint_damping, self.n, "joint_damping", allow_zero=True)
        self._frame_tables: dict[tuple[int, ...], FrameTable] = {}
        # (the bytes of q, M) of the last dynamics: an exact comparison of the configuration
        self._inertia_at: tuple[bytes, Array] | None = None

    @property
    def urdf_path(self) -> Path:
        """The URDF file the robot was built from, which the MuJoCo plant and
        `scaled_masses` read; InvalidInput for a robot built by `from_pinocchio`."""
        if self._urdf_path is None:
            raise InvalidInput(
                "robot",
                f"a RobotModel built from a pinocchio.Model ({self.model.name!r})",
                "a robot built from a URDF (RobotModel(path), from_urdf or "
                "from_example_robot_data): the MuJoCo plant and scaled_masses read the "
                "robot description (URDF file, meshes), which a pinocchio.Model lacks",
            )
        return self._urdf_path

    @property
    def joint_damping(self) -> Array:
        """Viscous joint friction D known to the model (n,) [Nms/rad]."""
        return self._joint_damping

    @joint_damping.setter
    def joint_damping(self, value: Array) -> None:
        self._joint_damping = np.asarray(value, dtype=float)
        self._damped = bool(self._joint_damping.any())

    # -- names -------------------------------------------------------------------------
    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model (links, joints, fixed frames)."""
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str) -> int:
        """Index of a frame, or UnknownName listing the valid frames."""
        if not self.model.existFrame(name):
            raise UnknownName("frame", name, self.frame_names)
        return int(self.model.getFrameId(name))

    def joint_anchor(self, frame: str, offset: Sequence[float] | Array) -> tuple[int, Array, Array]:
        """The JOINT frame carrying `frame`; `offset` [m] (given in `frame`) and the
        orientation of `frame`, both expressed in that joint frame: points on one link
        share one frame's jets."""
        fid = self.frame_id(frame)
        f = self.model.frames[fid]
        jid = f.parentJoint
        joint_frame = int(self.model.getFrameId(self.model.names[jid], pin.FrameType.JOINT))
        if joint_frame >= len(self.model.frames):  # no JOINT frame (the universe): use fid
            return fid, np.asarray(offset, dtype=float), np.eye(3)
        jMf = self.model.frames[joint_frame].placement.actInv(f.placement)
        local = jMf.act(np.asarray(offset, dtype=float))
        return joint_frame, np.array(local), np.array(jMf.rotation)

    def check_configuration(self, q: NDArray, what: str = "q") -> Array:
        """q as a float array of length n, finite, or InvalidInput."""
        arr = np.ascontiguousarray(q, dtype=np.float64)
        if arr.shape != (self.n,):
            raise InvalidInput(what, arr.shape, f"an array of shape ({self.n},)")
        if not math.isfinite(arr.dot(arr)):  # one call; NaN, inf (and |q| > 1e154) fail
            raise InvalidInput(what, arr, "finite values")
        return arr

    def frame_table(self, frame_ids: Sequence[int]) -> FrameTable:
        """The compiled table of these frames for the batched frame kernel (built once)."""
        key = tuple(int(f) for f in frame_ids)
        table = self._frame_tables.get(key)
        if table is None:
            table = self._frame_tables[key] = FrameTable(self.model, key)
        return table

    def check_state(self, q: NDArray, dq: NDArray) -> tuple[Array, Array]:
        """(q, q̇) as float arrays of length n, finite, or InvalidInput naming the bad one."""
        q_arr = np.ascontiguousarray(q, dtype=np.float64)  # the kernels read them as buffers
        dq_arr = np.ascontiguousarray(dq, dtype=np.float64)
        shape = (self.n,)
        if (
            q_arr.shape != shape
            or dq_arr.shape != shape
            or not math.isfinite(q_arr.dot(q_arr) + dq_arr.dot(dq_arr))
        ):
            return self.check_configuration(q, "q"), self.check_configuration(dq, "dq")
        return q_arr, dq_arr

    def inertia(self, q: Array, data: pin.Data | None = None) -> Array:
        """M(q) (n, n) [kg m²]: the one `dynamics` computed last when q is the same
        configuration (the cycle's single crba), else crba on `data` (default the robot's)."""
        cached = self._inertia_at
        if cached is not None and cached[0] == np.asarray(q, dtype=np.float64).tobytes():
            return cached[1]
        M = pin.crba(self.model, self.data if data is None else data, q)  # a fresh copy
        return M if FULL_MATRICES else symmetrised(M)

    # -- dynamics ------------------------------------------------------------------------
    def dynamics(
        self,
        q: Array,
        dq: Array,
        tau: Array | None = None,
        derivatives: bool = False,
        disturbance: Array | None = None,
        disturbance_rate: Array | None = None,
    ) -> Dynamics:
        """Dynamics of (1) at (q, q̇): M, M⁻¹, the non-input torques and q̈.

        The one place where the supervisor predicts q̈: every row drift, Φ, τ̇_no and the
        v ≥ 2 stencil read it from here, so a disturbance estimate given here reaches all of
        them: q̈ = M⁻¹(τ + τ̂_d − C q̇ − g − D q̇).

        Args:
            q: joint positions (n,) [rad].
            dq: joint velocities (n,) [rad/s].
            tau: joint torque (n,) [Nm]; None → q̈ is the drift q̈₀ = −M⁻¹ nle.
            derivatives: also return ∂q̈/∂q and ∂q̈/∂q̇ (ABA derivatives; needs tau).
            disturbance: τ̂_d (n,) [Nm], the estimated joint torque the model lacks
                (`invqp.MomentumObserver`, or the arm's own estimate); held constant in the
                partial derivatives. None: 0.
            disturbance_rate: dτ̂_d/dt (n,) [Nm/s] (None: 0), added to the jerk drift.
        """
        m, d = self.model, self.data
        damped = self._damped
        extra = self.joint_damping * dq if damped else self._zeros
        if disturbance is not None:
            extra = extra - disturbance
        if derivatives:
            if tau is None:
                raise InvalidInput("tau", None, "a torque when ABA derivatives are asked for")
            # q̈ = ABA(q, q̇, τ − D q̇ + τ̂_d): ∂q̈/∂q̇ gains −M⁻¹D
            effort = tau - extra
            pin.computeABADerivatives(m, d, q, dq, effort)
            Minv = symmetrised(d.Minv)
            ddq = d.ddq.copy()
            ddq_dq = d.ddq_dq.copy()
            ddq_dv = d.ddq_dv - Minv * self.joint_damping if damped else d.ddq_dv.copy()
            M = pin.crba(m, d, q) if FULL_MATRICES else symmetrised(pin.crba(m, d, q))  # a copy
            # M q̈ = τ − D q̇ + τ̂_d − (C q̇ + g): nle = τ − M q̈ without another RNEA pass
            nle = tau - np.dot(M, ddq)
        else:
            M = pin.crba(m, d, q) if FULL_MATRICES else symmetrised(pin.crba(m, d, q))  # a copy
            nle = pin.nonLinearEffects(m, d, q, dq) + extra
            Minv = pin.computeMinverse(m, d, q)  # a fresh copy (as crba's M)
            Minv = Minv if FULL_MATRICES else symmetrised(Minv)
            ddq = np.dot(Minv, (tau if tau is not None else 0.0) - nle)
            ddq_dq = ddq_dv = None
        self._inertia_at = (np.asarray(q, dtype=np.float64).tobytes(), M)
        return Dynamics(M, Minv, nle, ddq, ddq_dq, ddq_dv, disturbance_rate)

    def forward_dynamics(self, q: Array, dq: Array, tau: Array) -> Array:
        """q̈ = ABA(q, q̇, τ − D q̇) [rad/s²] (τ may include a disturbance estimate)."""
        return np.array(pin.aba(self.model, self.data, q, dq, tau - self.joint_damping * dq))

    def gravity(self, q: Array) -> Array:
        """g(q) [Nm]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    def frame_placement(self, q: Array, frame: str | int) -> tuple[Array, Array]:
        """World position (3,) [m] and rotation (3, 3) of a frame at q."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[fid]
        return np.array(oMf.translation), np.array(oMf.rotation)

    def frame_jacobian(self, q: Array, frame: str | int) -> Array:
        """Jacobian (6, n) of a frame, world-aligned at the frame origin (linear; angular)."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return np.array(
            pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        )

    def frame_jacobian_time_variation(self, q: Array, dq: Array, frame: str | int) -> Array:
        """J̇ (6, n) of a frame, world-aligned at the frame origin [1/s]."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        pin.updateFramePlacements(self.model, self.data)
        return np.array(
            pin.getFrameJacobianTimeVariation(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        )
