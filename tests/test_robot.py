"""golden.robot: the constants it serves are the URDF's, and every URDF it cannot serve is refused."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from golden.robot import load_robot


def urdf_limits(path, names):
    """Limits read straight from the URDF XML, independently of the loader's parser."""
    joints = {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}
    rows = [joints[n].find("limit") for n in names]
    return {key: np.array([float(r.get(key)) for r in rows])
            for key in ("lower", "upper", "velocity", "effort")}


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_limits_are_the_urdf_values(name):
    robot = load_robot(name)
    lim = urdf_limits(robot.urdf, robot.joint_names)
    np.testing.assert_array_equal(robot.q_min, lim["lower"])
    np.testing.assert_array_equal(robot.q_max, lim["upper"])
    np.testing.assert_array_equal(robot.dq_max, lim["velocity"])
    np.testing.assert_array_equal(robot.tau_max, lim["effort"])


def test_panda_keeps_the_arm_locks_the_fingers_and_uses_the_tcp():
    robot = load_robot("panda")
    assert robot.n == 7 and robot.ee_frame == "panda_hand_tcp"
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert set(robot.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert robot.urdf.is_relative_to(robot.urdf.parents[3])  # resolved inside the package


def test_per_joint_constants_have_their_shapes_and_physics():
    robot = load_robot("panda")
    n = robot.n
    assert robot.axis.shape == (n, 3) and np.allclose(np.linalg.norm(robot.axis, axis=1), 1)
    assert robot.R_parent.shape == (n, 3, 3) and robot.p_parent.shape == (n, 3)
    assert np.allclose(robot.R_parent @ robot.R_parent.transpose(0, 2, 1), np.eye(3))
    assert np.all(robot.mass > 0)
    for inertia in robot.inertia:      # symmetric positive definite, triangle inequality
        eig = np.linalg.eigvalsh(inertia)
        assert np.allclose(inertia, inertia.T) and np.all(eig > 0)
        assert eig[0] + eig[1] >= eig[2] - 1e-12


def test_fixed_bodies_are_merged_into_their_parent_link():
    """Total mass = every URDF link's mass below the base (hand and fingers end up in link 7)."""
    robot = load_robot("panda")
    root = ET.parse(robot.urdf).getroot()
    masses = {l.get("name"): float(l.find("inertial/mass").get("value"))
              for l in root.iter("link") if l.find("inertial/mass") is not None}
    masses.pop("panda_link0", None)      # the fixed base carries no joint
    assert np.isclose(robot.mass.sum(), sum(masses.values()))


# --- refused URDFs -------------------------------------------------------------------------------

LINK = '<link name="{0}"><inertial><mass value="1"/><origin xyz="0 0 0.1"/>' \
       '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
JOINT = '<joint name="{0}" type="{1}"><parent link="{2}"/><child link="{3}"/>' \
        '<origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>{4}</joint>'
LIMIT = '<limit lower="-1" upper="1" velocity="1" effort="10"/>'


def write_urdf(tmp_path, joints):
    """A chain base -> l1 -> ... with the given (type, parent, child) joints."""
    links = {"base"} | {c for _, p, c in joints} | {p for _, p, c in joints}
    body = "".join(LINK.format(l) for l in sorted(links))
    body += "".join(JOINT.format(f"j_{c}", t, p, c, "" if t in ("fixed", "floating", "planar")
                                 else LIMIT) for t, p, c in joints)
    path = tmp_path / "robot.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="test">{body}</robot>')
    return str(path)


def test_a_valid_synthetic_chain_loads(tmp_path):
    urdf = write_urdf(tmp_path, [("revolute", "base", "l1"), ("revolute", "l1", "l2"),
                                 ("fixed", "l2", "tip")])
    robot = load_robot(urdf)
    assert robot.n == 2 and robot.ee_frame == "tip"


def test_unknown_robot_name_is_refused():
    with pytest.raises(ValueError, match="unknown robot 'no_such_arm'"):
        load_robot("no_such_arm")


def test_missing_urdf_file_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_robot(str(tmp_path / "missing.urdf"))


def test_missing_frame_is_refused():
    with pytest.raises(ValueError, match="no frame named 'gripper_site'"):
        load_robot("panda", ee_frame="gripper_site")


@pytest.mark.parametrize("kind,word", [("prismatic", "prismatic"), ("floating", "floating"),
                                       ("planar", "planar")])
def test_non_revolute_joint_in_the_chain_is_refused(tmp_path, kind, word):
    urdf = write_urdf(tmp_path, [("revolute", "base", "l1"), (kind, "l1", "l2"),
                                 ("revolute", "l2", "l3")])
    with pytest.raises(ValueError, match=f"j_l2.*{word}"):
        load_robot(urdf, ee_frame="l3")


def test_prismatic_finger_as_end_effector_is_refused():
    with pytest.raises(ValueError, match="panda_finger_joint1.*prismatic"):
        load_robot("panda", ee_frame="panda_leftfinger")


def test_continuous_joint_is_refused(tmp_path):
    urdf = write_urdf(tmp_path, [("revolute", "base", "l1"), ("continuous", "l1", "l2")])
    with pytest.raises(ValueError, match="j_l2.*continuous"):
        load_robot(urdf)


def test_branching_tree_without_an_end_effector_is_refused(tmp_path):
    urdf = write_urdf(tmp_path, [("revolute", "base", "l1"), ("revolute", "l1", "a"),
                                 ("revolute", "l1", "b")])
    with pytest.raises(ValueError, match="branches into tips.*'a'.*'b'"):
        load_robot(urdf)
    assert load_robot(urdf, ee_frame="a").n == 2     # choosing a tip locks the other branch


def test_frame_on_the_base_is_refused(tmp_path):
    urdf = write_urdf(tmp_path, [("fixed", "base", "plate"), ("revolute", "base", "l1")])
    with pytest.raises(ValueError, match="fixed to the base"):
        load_robot(urdf, ee_frame="plate")


# --- URDFs in which a joint and a link share a name ---------------------------------------------

# Real arms from example-robot-data: z1's fixed joint "gripperStator" and its child link of the
# same name (the link named as end effector); so100's revolute joint "gripper" and its parent
# link "gripper" (the joint is locked when that link is the end effector).
SHARED = [("z1", "gripperStator"), ("so100", "gripper")]
SHARED_SEED = 4408


@pytest.mark.parametrize("name,ee", SHARED)
def test_arm_whose_joint_and_link_share_a_name_loads_with_the_link_as_end_effector(name, ee):
    import pinocchio as pin

    from golden.referee import PinocchioReferee
    robot = load_robot(name, ee_frame=ee)
    root = ET.parse(robot.urdf).getroot()
    assert ee in {j.get("name") for j in root.findall("joint")} & {l.get("name") for l in
                                                                root.findall("link")}
    ref = PinocchioReferee(robot)
    assert ref.model.frames[ref.frame].type == pin.FrameType.BODY
    # The chain ends at the link: its parent joint is the last kept joint, the rest is locked.
    parent = {j.find("child").get("link"): j for j in root.findall("joint")}
    joint = parent[ee]
    while joint.get("type") == "fixed":
        joint = parent[joint.find("parent").get("link")]
    assert robot.joint_names[-1] == joint.get("name")
    if name == "so100":
        assert robot.locked_joints == ("gripper",)      # locked although a link has its name


def _rel_err(a, b):
    axes = tuple(range(1, a.ndim))
    return np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)


@pytest.mark.parametrize("name,ee", SHARED)
def test_arm_whose_joint_and_link_share_a_name_matches_pinocchio(name, ee):
    """golden.tsctc.terms against the referee as tests/test_golden_tsctc.py does (1e-9 relative;
    Lambda and hx also cond * 1e-15). so100 has 5 joints, so its 6 x 6 J M^-1 J^T is singular:
    Lambda and hx are compared with damping 0.01 there. The fixed dataflow model serves it too
    (SI_TOLERANCE against Pinocchio)."""
    from golden.fixed.dataflow.top import SI_TOLERANCE, fixed_constants, quantize_states, run_dataflow, to_si
    from golden.referee import PinocchioReferee
    from golden.tsctc import terms
    from sim.vectors import pinocchio_outputs
    robot = load_robot(name, ee_frame=ee)
    rng = np.random.default_rng(SHARED_SEED)
    print(f"seed={SHARED_SEED} robot={name} ee={ee}")
    q, dq = robot.random_states(300, rng)
    damping = 0.01 if robot.n < 6 else 0.0
    golden = terms(robot, q, dq, damping=damping)
    ref = PinocchioReferee(robot).terms(q, dq, damping=damping)
    for k in ("p", "R", "J", "dx", "dJdq", "M", "h"):
        assert _rel_err(getattr(golden, k), ref[k]).max() <= 1e-9, k
    tol = np.maximum(1e-9, np.linalg.cond(ref["Lambda_inv"]) * 1e-15)
    for k in ("Lambda", "hx"):
        assert np.all(_rel_err(getattr(golden, k), ref[k]) <= tol), k
    qf, dqf, _ = quantize_states(q, dq)
    si = to_si(run_dataflow(fixed_constants(robot), qf, dqf))
    pin_out = pinocchio_outputs(robot, q, dq)
    for k in ("p", "R", "dx", "dJdq", "h"):
        assert np.abs(si[k] - pin_out[k]).max() <= SI_TOLERANCE[k], k
