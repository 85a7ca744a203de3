"""The robot model: the single source of every robot constant in Corki-HW.

`load_robot(name_or_urdf, ee_frame=None)` reads a URDF (a name from example-robot-data, or a path)
and keeps the serial chain of revolute joints from the base to the end-effector frame. Joints off
that chain (the Panda's fingers, say) are locked at their neutral position and fixed joints are
merged into their parent link, so each kept joint carries one rigid body.

Per joint i (0-based, base to tip), as NumPy arrays:

    axis[i]          (3,)   joint axis in joint i's frame (unit vector)
    R_parent[i]      (3,3)  rotation of joint i's frame in joint i-1's frame (the world for i = 0)
    p_parent[i]      (3,)   origin of joint i's frame in joint i-1's frame, m
    mass[i]                 link mass, kg
    com[i]           (3,)   centre of mass in joint i's frame, m
    inertia[i]       (3,3)  rotational inertia about the centre of mass, joint i's axes, kg m^2
    q_min, q_max, dq_max, tau_max   (n,)  limits, rad, rad/s, N m
    R_ee, p_ee              end-effector frame in the last joint's frame

A joint and a link may share a name (z1's "gripperStator", so100's "gripper"): the end effector
is named by a link, so the BODY frame is taken where a name is ambiguous (`frame_id`), and such
joints are locked like any other (`_reduced`).

Unbounded (continuous) revolute joints are refused: the hardware's angle formats need a finite
range. URDF parsing and the merging of fixed / locked bodies use Pinocchio's parser, so the
golden models and the referee agree on what the URDF says; the golden *algorithms* never call
Pinocchio.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])

# name -> (URDF path inside example-robot-data's robots/ folder, default end-effector frame)
KNOWN_ROBOTS = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
}

_REVOLUTE_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
                  "JointModelRZ": (0.0, 0.0, 1.0)}


def robots_dir() -> Path:
    """example-robot-data's robots/ folder, found through the installed distribution."""
    dist = metadata.distribution("example-robot-data")
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial revolute arm as the golden models and the RTL generators see it: every
    constant from its URDF (load_robot), n joints from the base to ee_frame."""
    name: str
    urdf: Path
    ee_frame: str
    joint_names: tuple
    axis: np.ndarray
    R_parent: np.ndarray
    p_parent: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray
    R_ee: np.ndarray
    p_ee: np.ndarray
    gravity: np.ndarray = field(default_factory=lambda: GRAVITY.copy())
    locked_joints: tuple = ()

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def q_home(self) -> np.ndarray:
        """Middle of the joint range (a neutral pose that is always within limits)."""
        return 0.5 * (self.q_min + self.q_max)

    def pinocchio_model(self):
        """The same reduced chain as a Pinocchio model, for the referee in tests and benchmarks."""
        import pinocchio as pin
        full = pin.buildModelFromUrdf(str(self.urdf))
        return _reduced(full, [full.getJointId(nm) for nm in self.locked_joints])

    def random_states(self, count: int, rng: np.random.Generator, dq_scale: float = 1.0):
        """Seeded (q, dq) batches uniformly within the position and velocity limits."""
        q = rng.uniform(self.q_min, self.q_max, size=(count, self.n))
        dq = rng.uniform(-self.dq_max, self.dq_max, size=(count, self.n)) * dq_scale
        return q, dq


def _resolve(name_or_urdf) -> tuple[str, Path, str | None]:
    text = str(name_or_urdf)
    if text in KNOWN_ROBOTS:
        rel, ee = KNOWN_ROBOTS[text]
        return text, robots_dir() / rel, ee
    path = Path(text)
    if path.suffix == ".urdf" or path.exists():
        if not path.is_file():
            raise ValueError(f"URDF file not found: {text}")
        return path.stem, path, None
    matches = sorted(robots_dir().glob(f"*/urdf/{text}.urdf"))
    if matches:
        return text, matches[0], None
    raise ValueError(f"unknown robot {text!r}: give a URDF path or one of {sorted(KNOWN_ROBOTS)} "
                     "(or the stem of a URDF in example-robot-data)")


def frame_id(model, name: str) -> int:
    """Index of the Pinocchio frame `name`. URDFs may give a joint and a link the same name
    (several arms in example-robot-data do), and then several frames carry it: a user names a
    link as the end effector, so the BODY frame is taken. ValueError if no frame has the name,
    or several do and not exactly one of them is a BODY frame."""
    import pinocchio as pin
    found = [i for i, f in enumerate(model.frames) if f.name == name]
    if len(found) > 1:
        found = [i for i in found if model.frames[i].type == pin.FrameType.BODY]
        if len(found) != 1:
            raise ValueError(f"several frames are named {name!r} and {len(found)} of them are "
                             "link (BODY) frames")
    if not found:
        raise ValueError(f"no frame named {name!r}")
    return found[0]


def _reduced(full, locked_ids):
    """pin.buildReducedModel(full, locked_ids, neutral), also when a locked joint shares its
    name with another frame (a link of the same name): Pinocchio looks the joint's frame up by
    name alone and raises "Several frames match the filter". Such joints are renamed for the
    reduction and their frames (now fixed) get the original name back."""
    import pinocchio as pin
    if not locked_ids:
        return full
    full = full.copy()
    taken = {f.name for f in full.frames}
    renamed = {}
    for j in locked_ids:
        name = full.names[j]
        if sum(f.name == name for f in full.frames) > 1:
            tmp = name + "#locked"
            while tmp in taken:
                tmp += "#"
            taken.add(tmp)
            renamed[tmp] = name
            full.names[j] = tmp
            for i in range(len(full.frames)):
                f = full.frames[i]
                if f.name == name and f.type == pin.FrameType.JOINT and f.parentJoint == j:
                    f.name = tmp
                    full.frames[i] = f
    model = pin.buildReducedModel(full, list(locked_ids), pin.neutral(full))
    for i in range(len(model.frames)):
        f = model.frames[i]
        if f.name in renamed:
            f.name = renamed[f.name]
            model.frames[i] = f
    return model


def _tip_frames(model) -> list[str]:
    """Body frames that no other body frame hangs from: the tips of the kinematic tree."""
    import pinocchio as pin
    bodies = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
    # A body's frame hangs from its joint frame, which hangs from the parent body's frame.
    has_child = set()
    for i in bodies:
        parent = model.frames[i].parentFrame
        while parent > 0 and model.frames[parent].type != pin.FrameType.BODY:
            parent = model.frames[parent].parentFrame
        has_child.add(parent)
    return [model.frames[i].name for i in bodies if i not in has_child and i != 0]


def _parse_urdf(pin, urdf: Path):
    """Pinocchio's model of the URDF file, or one ValueError naming the problem. The XML is
    checked first (a file that is not XML gets the parser's line and column); urdfdom prints
    its own errors straight to the process's stderr (file descriptor 2), so that is captured
    while it parses and the first line goes into the ValueError instead (passed on unchanged
    when the parse succeeds)."""
    import os
    import sys
    import tempfile
    import xml.etree.ElementTree as ET
    try:
        ET.parse(urdf)
    except ET.ParseError as exc:
        raise ValueError(f"cannot parse URDF {urdf.name}: not well-formed XML ({exc})") from None
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as cap:
        os.dup2(cap.fileno(), 2)
        try:
            full = pin.buildModelFromUrdf(str(urdf))
            error = None
        except Exception as exc:  # Pinocchio raises RuntimeError / ValueError for bad URDFs
            full, error = None, exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        said = cap.read().decode(errors="replace")
    if error is not None:
        lines = [x.strip() for x in said.splitlines() if x.strip()]
        why = f" ({lines[0]})" if lines else ""
        raise ValueError(f"cannot parse URDF {urdf.name}: {error}{why}") from None
    if said:
        sys.stderr.write(said)
    return full


def load_robot(name_or_urdf="panda", ee_frame: str | None = None) -> Robot:
    """Load a robot (see module docstring). Raises ValueError for anything it cannot serve."""
    import pinocchio as pin

    name, urdf, default_ee = _resolve(name_or_urdf)
    full = _parse_urdf(pin, urdf)

    ee = ee_frame or default_ee
    if ee is None:
        tips = _tip_frames(full)
        if len(tips) != 1:
            raise ValueError(f"{urdf.name}: the kinematic tree branches into tips {tips}; "
                             "pass ee_frame= to choose the end effector")
        ee = tips[0]
    try:
        frame = full.frames[frame_id(full, ee)]
    except ValueError as exc:
        raise ValueError(f"{urdf.name}: {exc}") from None

    chain = []
    j = frame.parentJoint
    while j > 0:
        chain.append(j)
        j = full.parents[j]
    chain.reverse()
    if not chain:
        raise ValueError(f"{urdf.name}: frame {ee!r} is fixed to the base; no joint moves it")
    for j in chain:
        kind = full.joints[j].shortname()
        nm = full.names[j]
        if "Prismatic" in kind or kind in ("JointModelPX", "JointModelPY", "JointModelPZ"):
            raise ValueError(f"{urdf.name}: joint {nm!r} on the chain to {ee!r} is prismatic; "
                             "only revolute joints are supported")
        if "FreeFlyer" in kind or "Planar" in kind or "Spherical" in kind or "Composite" in kind:
            raise ValueError(f"{urdf.name}: joint {nm!r} on the chain to {ee!r} is a "
                             f"floating/planar/multi-DoF joint ({kind}); only revolute joints "
                             "are supported")
        if kind.startswith("JointModelRUB"):
            raise ValueError(f"{urdf.name}: joint {nm!r} is continuous (unbounded revolute); "
                             "the fixed-point angle formats need finite limits")
        if kind not in _REVOLUTE_AXES and kind != "JointModelRevoluteUnaligned":
            raise ValueError(f"{urdf.name}: joint {nm!r} has unsupported type {kind}")

    locked_ids = [j for j in range(1, full.njoints) if j not in chain]
    locked = tuple(full.names[j] for j in locked_ids)
    model = _reduced(full, locked_ids)
    assert model.njoints - 1 == len(chain) and model.nq == len(chain)

    n = len(chain)
    axis = np.zeros((n, 3))
    R_parent = np.zeros((n, 3, 3))
    p_parent = np.zeros((n, 3))
    mass = np.zeros(n)
    com = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for i in range(n):
        jm = model.joints[i + 1]
        kind = jm.shortname()
        axis[i] = _REVOLUTE_AXES[kind] if kind in _REVOLUTE_AXES else np.asarray(
            jm.extract().axis if hasattr(jm, "extract") else jm.axis)
        X = model.jointPlacements[i + 1]
        R_parent[i], p_parent[i] = X.rotation, X.translation
        body = model.inertias[i + 1]
        mass[i], com[i], inertia[i] = body.mass, body.lever, body.inertia

    q_min = np.array(model.lowerPositionLimit, dtype=float)
    q_max = np.array(model.upperPositionLimit, dtype=float)
    if not (np.all(np.isfinite(q_min)) and np.all(np.isfinite(q_max)) and np.all(q_max > q_min)):
        raise ValueError(f"{urdf.name}: joint position limits must be finite with lower < upper, "
                         f"got {q_min} .. {q_max}")
    dq_max = np.array(model.velocityLimit, dtype=float)
    tau_max = np.array(model.effortLimit, dtype=float)
    if np.any(dq_max <= 0) or np.any(tau_max <= 0):
        raise ValueError(f"{urdf.name}: velocity and effort limits must be positive")

    ee_model = model.frames[frame_id(model, ee)]
    return Robot(
        name=name, urdf=urdf, ee_frame=ee,
        joint_names=tuple(model.names[1:]),
        axis=axis, R_parent=R_parent, p_parent=p_parent,
        mass=mass, com=com, inertia=inertia,
        q_min=q_min, q_max=q_max, dq_max=dq_max, tau_max=tau_max,
        R_ee=np.array(ee_model.placement.rotation), p_ee=np.array(ee_model.placement.translation),
        locked_joints=locked,
    )
