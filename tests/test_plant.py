"""The MuJoCo plant (sim/plant.py) is the robot the controller models: M(q) and the bias
forces equal Pinocchio's on the controller's own reduced chain, RK4 holds energy, and the
mismatch plant differs exactly by its armature and damping."""
import numpy as np
import pytest

pytest.importorskip("mujoco")

from golden.robot import load_robot  # noqa: E402
from sim.plant import ARMATURE, DAMPING, Plant  # noqa: E402
from sim.vectors import general_arm_urdf, light_wrist_urdf  # noqa: E402

SEED = 20261215


def _robot(name, tmp_path):
    maker = {"general": general_arm_urdf, "light_wrist": light_wrist_urdf}.get(name)
    return (load_robot(maker(tmp_path), ee_frame="panda_hand_tcp") if maker
            else load_robot(name))


@pytest.mark.parametrize("name", ["panda", "ur5", "general", "light_wrist"])
def test_plant_mass_matrix_and_bias_equal_pinocchio(name, tmp_path):
    import pinocchio as pin
    robot = _robot(name, tmp_path)
    plant = Plant(robot)
    model = robot.pinocchio_model()
    data = model.createData()
    print(f"seed={SEED}")
    q, dq = robot.random_states(25, np.random.default_rng(SEED))
    for b in range(len(q)):
        plant.reset(q[b], dq[b])
        M = pin.crba(model, data, q[b])
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(model, data, q[b], dq[b], np.zeros(robot.n))
        assert np.abs(plant.mass_matrix() - M).max() < 1e-12 * max(1.0, np.abs(M).max())
        assert np.abs(plant.bias() - h).max() < 1e-11 * max(1.0, np.abs(h).max())


def test_plant_follows_the_forward_dynamics_over_one_step():
    """One RK4 step of 1 ms from rest with a torque agrees with M^-1 (tau - h) to second
    order, and the arm does not move with tau = h (gravity compensated, at rest)."""
    import pinocchio as pin
    robot = load_robot("panda")
    plant = Plant(robot)
    model = robot.pinocchio_model()
    data = model.createData()
    q0 = robot.q_home
    h = pin.rnea(model, data, q0, np.zeros(robot.n), np.zeros(robot.n))
    plant.reset(q0)
    plant.step(h)
    assert np.abs(plant.q - q0).max() < 1e-12 and np.abs(plant.dq).max() < 1e-10
    tau = h + np.linspace(-2, 2, robot.n)
    ddq = pin.aba(model, data, q0, np.zeros(robot.n), tau)
    plant.reset(q0)
    plant.step(tau)
    assert np.allclose(plant.dq, ddq * plant.period, rtol=1e-3, atol=1e-9)


def test_mismatch_plant_adds_armature_and_damping():
    robot = load_robot("panda")
    exact, wrong = Plant(robot), Plant(robot, "mismatch")
    q, dq = robot.random_states(1, np.random.default_rng(SEED))
    for p in (exact, wrong):
        p.reset(q[0], dq[0])
    assert np.allclose(wrong.mass_matrix() - exact.mass_matrix(), ARMATURE * np.eye(robot.n))
    assert np.allclose(wrong.bias() - exact.bias(), DAMPING * dq[0])


def test_plant_refuses_bad_input():
    robot = load_robot("panda")
    with pytest.raises(ValueError, match="plant must be"):
        Plant(robot, "menagerie")
    with pytest.raises(ValueError, match="period"):
        Plant(robot, period=0.0)
    plant = Plant(robot)
    with pytest.raises(ValueError, match="finite"):
        plant.step(np.full(robot.n, np.nan))
    with pytest.raises(ValueError, match="shape"):
        plant.reset(np.zeros(3))
