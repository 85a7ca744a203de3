"""The robot the controller drives in closed loop: a MuJoCo model built from the same URDF.

    plant = Plant(robot, kind="exact", period=1e-3)     # or kind="mismatch"
    plant.reset(q0)
    plant.step(tau)                                     # one control period, RK4
    plant.q, plant.dq

Built from `robot.urdf` (golden.robot: the very file the controller's constants come from):
visuals and collisions stripped (no meshes are needed), every joint off the controlled chain
made fixed at 0 (as golden.robot's reduced model locks it: finger joints, other branches),
the URDF's inertias kept (compiler inertiafromgeom="false"), gravity robot.gravity. MuJoCo's
integrator is RK4 at the control period: tau is held for the whole period, as a 1 kHz torque
interface holds it. Euler and implicitfast drift by ~4e-3 rad in 0.25 s where RK4 stays
within 5e-10 (SPEC, toolchain facts).

kind "exact": joint damping 0 (the URDF's <dynamics damping> is dropped: Pinocchio's model,
which the controller is, has none), no armature, so M(q) and the bias forces equal
Pinocchio's (tests/test_plant.py, ~1e-14). kind "mismatch": armature ARMATURE and damping
DAMPING per joint, exactly how MuJoCo Menagerie's Panda differs from this URDF: the case
where the controller's model is wrong. Joint limits stay what the URDF says (MuJoCo's limit
constraints act at them, as a real arm's end stops would).
"""
from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

KINDS = ("exact", "mismatch")
ARMATURE = 0.1      # kg m^2 per joint, the "mismatch" plant (MuJoCo Menagerie's Panda)
DAMPING = 1.0       # N m s / rad per joint, the "mismatch" plant


def plant_urdf(robot) -> str:
    """`robot.urdf` as MuJoCo should load it (module docstring) -> XML text."""
    tree = ET.parse(robot.urdf)
    root = tree.getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    chain = set(robot.joint_names)
    for joint in root.iter("joint"):
        if joint.get("name") not in chain and joint.get("type") != "fixed":
            joint.set("type", "fixed")
            for tag in ("limit", "mimic", "dynamics", "axis", "safety_controller",
                        "calibration"):
                for el in joint.findall(tag):
                    joint.remove(el)
    for el in root.findall("mujoco"):
        root.remove(el)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", inertiafromgeom="false",
                  fusestatic="false")
    return ET.tostring(root, encoding="unicode")


class Plant:
    """MuJoCo simulation of `robot` (module docstring): reset(q0, dq0), step(tau) advances
    one `period` with tau (n,) N m held; q, dq (n,) in the controller's joint order; kind
    "exact" or "mismatch". Refuses a kind it does not know, a period <= 0 and non-finite
    torques (ValueError)."""

    def __init__(self, robot, kind: str = "exact", period: float = 1e-3):
        import mujoco
        if kind not in KINDS:
            raise ValueError(f"plant must be one of {KINDS}, got {kind!r}")
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"the control period must be > 0 s, got {period}")
        self.robot, self.kind, self.period = robot, kind, float(period)
        with tempfile.TemporaryDirectory() as tmp:    # MuJoCo resolves paths from the file
            path = Path(tmp) / "plant.urdf"
            path.write_text(plant_urdf(robot))
            self.model = mujoco.MjModel.from_xml_path(str(path))
        m = self.model
        if m.nv != robot.n:
            raise ValueError(f"{robot.name}: MuJoCo sees {m.nv} joints, the controller {robot.n}")
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, nm) for nm in robot.joint_names]
        self.dof = np.array([m.jnt_dofadr[j] for j in ids])
        self.qpos = np.array([m.jnt_qposadr[j] for j in ids])
        m.opt.gravity[:] = robot.gravity
        m.opt.timestep = self.period
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.dof_damping[:] = DAMPING if kind == "mismatch" else 0.0
        m.dof_armature[:] = ARMATURE if kind == "mismatch" else 0.0
        self.data = mujoco.MjData(m)
        self._mj = mujoco
        self.reset(robot.q_home)

    def reset(self, q0, dq0=None):
        """Put the arm at q0 (n,) with velocity dq0 (default 0), time 0."""
        q0 = np.asarray(q0, float)
        dq0 = np.zeros(self.robot.n) if dq0 is None else np.asarray(dq0, float)
        if q0.shape != (self.robot.n,) or dq0.shape != (self.robot.n,):
            raise ValueError(f"q0 and dq0 must have shape ({self.robot.n},)")
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos] = q0
        self.data.qvel[self.dof] = dq0
        self._mj.mj_forward(self.model, self.data)

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self.qpos].copy()

    @property
    def dq(self) -> np.ndarray:
        return self.data.qvel[self.dof].copy()

    def step(self, tau):
        """Apply joint torques tau (n,) N m for one period."""
        tau = np.asarray(tau, float)
        if tau.shape != (self.robot.n,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"tau must be {self.robot.n} finite values, got {tau}")
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self.dof] = tau
        self._mj.mj_step(self.model, self.data)

    def mass_matrix(self) -> np.ndarray:
        """M(q) (n, n) at the current state, in the controller's joint order."""
        full = np.zeros((self.model.nv, self.model.nv))
        self._mj.mj_fullM(self.model, self.data, full)
        return full[np.ix_(self.dof, self.dof)]

    def bias(self) -> np.ndarray:
        """The forces M ddq = tau - bias() leaves: C(q, dq) dq + g(q) (n,), plus the joint
        damping D dq of the mismatch plant."""
        self._mj.mj_forward(self.model, self.data)
        return (self.data.qfrc_bias[self.dof] - self.data.qfrc_passive[self.dof]).copy()
