import numpy as np
import pytest

from playback import HandChain, Simulation
from playback.robot import build_urdf


def test_urdf_is_what_the_generator_writes(robot):
    assert robot.urdf_path.read_text() == build_urdf.render()


def test_twenty_five_revolute_joints_nao_layout(robot):
    names = robot.joint_names
    assert len(names) == 25
    assert sum(n.startswith("Head") for n in names) == 2
    for side in "LR":
        arm = ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "WristYaw", "Hand")
        assert [
            n
            for n in names
            if n.startswith(side) and not any(p in n for p in ("Hip", "Knee", "Ankle"))
        ] == [f"{side}{j}" for j in arm]
    legs = [n for n in names if any(p in n for p in ("Hip", "Knee", "Ankle"))]
    assert len(legs) == 11
    assert np.all(robot.lower < robot.upper)
    assert np.all(robot.velocity_limits > 0)
    assert np.all((robot.rest >= robot.lower) & (robot.rest <= robot.upper))


def test_loads_in_pybullet_fixed_and_about_058_m_tall(robot):
    with Simulation(robot) as sim:
        p, body = sim._p, sim._body
        boxes = [p.getAABB(body, j, physicsClientId=sim._client) for j in range(-1, 25)]
        height = max(b[1][2] for b in boxes) - min(b[0][2] for b in boxes)
        masses = [p.getDynamicsInfo(body, j, physicsClientId=sim._client)[0] for j in range(-1, 25)]
        before = p.getBasePositionAndOrientation(body, physicsClientId=sim._client)
        for _ in range(100):
            p.stepSimulation(physicsClientId=sim._client)
        after = p.getBasePositionAndOrientation(body, physicsClientId=sim._client)
    assert 0.55 < height < 0.61
    # a fixed base reports mass 0
    assert all(m > 0 for m in masses[1:]) and 3.0 < sum(masses[1:]) < 5.0
    assert np.allclose(before[0], after[0])  # the torso is fixed


def test_forward_kinematics_matches_pybullet(robot):
    chain = HandChain(robot)
    rng = np.random.default_rng(0)
    q = rng.uniform(chain.lower, chain.upper, (10, chain.n))
    mine = chain.forward(q)
    with Simulation(robot) as sim:
        for qi, expected in zip(q, mine, strict=True):
            sim.reset(robot.full_posture(qi)[0])
            assert np.linalg.norm(sim.hand_point() - expected) < 1e-6


def test_ik_reaches_database_spirals_within_limits(robot, database):
    chain = HandChain(robot)
    result = chain.solve_paths(chain.home() + database.trajectories[::7])
    assert np.percentile(result.error, 95) <= 5e-4
    assert np.all(result.q >= chain.lower) and np.all(result.q <= chain.upper)
    # Neighbouring samples get neighbouring postures.
    assert np.abs(np.diff(result.q, axis=1)).max() < 0.2


def test_ik_clamps_an_unreachable_target_and_reports_the_error(robot):
    chain = HandChain(robot)
    far = chain.home() + np.array([[1.0, 0.0, 0.0]])
    result = chain.solve(far)
    assert result.error[0] > 0.5
    assert np.all(result.q >= chain.lower) and np.all(result.q <= chain.upper)


@pytest.mark.parametrize("bad", ["x,y", "x,y,w", "x,x,y"])
def test_axes_spec_rejects_non_permutations(bad):
    from ingest import parse_axes

    with pytest.raises(ValueError):
        parse_axes(bad)
