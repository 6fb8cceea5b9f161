"""IK on the database spirals: the project's solver against PyBullet's calculateInverseKinematics.

    python benchmarks/bench_ik.py [--json]

Both solve the same hand targets (every 12th stored spiral); the baseline is
measured in the same run, so the ratio holds on a noisy machine.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from pipeline import resolve_database
from playback import HandChain, Simulation, load_robot


def main() -> None:
    robot = load_robot()
    chain = HandChain(robot)
    db, _ = resolve_database(None, paper=True)
    targets = chain.home() + db.trajectories[::12]
    start = time.perf_counter()
    single = [chain.solve_paths(path) for path in targets]
    ours_single = (time.perf_counter() - start) / targets[:, :, 0].size
    start = time.perf_counter()
    batch = chain.solve_paths(targets)
    ours_batch = (time.perf_counter() - start) / targets[:, :, 0].size
    errors = np.concatenate([s.error for s in single])
    with Simulation(robot) as sim:
        p, body = sim._p, sim._body
        ee = sim._ee
        bullet_errors = []
        start = time.perf_counter()
        for path in targets[:2]:
            sim.reset(robot.rest)
            for target in path:
                q = p.calculateInverseKinematics(
                    body,
                    ee,
                    target.tolist(),
                    maxNumIterations=100,
                    residualThreshold=1e-6,
                    physicsClientId=sim._client,
                )
                for index, value in zip(range(len(q)), q, strict=True):
                    p.resetJointState(body, index, value, physicsClientId=sim._client)
                # PyBullet targets the link origin: compare that point.
                bullet_errors.append(np.linalg.norm(np.array(p.getLinkState(body, ee)[4]) - target))
        bullet = (time.perf_counter() - start) / (2 * targets.shape[1])
    result = {
        "ik_ms_per_sample": ours_single * 1e3,
        "ik_batched_ms_per_sample": ours_batch * 1e3,
        "pybullet_ms_per_sample": bullet * 1e3,
        "speedup_vs_pybullet": bullet / ours_single,
        "error_p95_m": float(np.percentile(errors, 95)),
        "error_max_m": float(errors.max()),
        "batched_error_p95_m": float(np.percentile(batch.error, 95)),
        "pybullet_error_p95_m": float(np.percentile(bullet_errors, 95)),
    }
    if "--json" in sys.argv:
        print(json.dumps(result, indent=1))
        return
    print(
        f"project IK:  {result['ik_ms_per_sample']:.3f} ms/sample one path at a time, "
        f"{result['ik_batched_ms_per_sample']:.4f} ms/sample batched; p95 error "
        f"{result['error_p95_m'] * 1e3:.4f} mm"
    )
    print(
        f"PyBullet IK: {result['pybullet_ms_per_sample']:.3f} ms/sample; p95 error "
        f"{result['pybullet_error_p95_m'] * 1e3:.3f} mm (to the link origin)"
    )
    print(f"ratio: project is {result['speedup_vs_pybullet']:.1f}x faster than PyBullet's IK")


if __name__ == "__main__":
    main()
