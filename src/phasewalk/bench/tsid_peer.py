"""TSID's control tick on phasewalk's recorded states: the optional peer of ``bench -s tick``.

Run by :mod:`phasewalk.bench.tick` as a subprocess with the TSID environment's python
(``scripts/setup_tsid.sh``); it imports only numpy, pinocchio and tsid, never phasewalk:

    python tsid_peer.py URDF STATES ROUNDS {point,sole} HALF_LENGTH HALF_WIDTH MU

It builds the same robot on a free-flyer base, and per recorded state (the file of
``phasewalk.tickgen.write_states``) sets up TSID's ``InverseDynamicsFormulationAccForce`` with
the same 9 tasks phasewalk tracks exactly — hip position (``TaskSE3Equality`` on the trunk,
position part), trunk orientation (its rotation part), swing-ankle position
(``TaskSE3Equality``, position) — with the same K_P, K_D and reference p, ṗ, p̈, and the
stance foot as a ``ContactPoint`` (3D, friction cone) or a ``Contact6d`` (the 0.2 m × 0.1 m
sole's four corners, friction and CoP). It times ``computeProblemData`` + ``solve`` (eiquadprog,
``SolverHQuadProgFast``) per tick and prints ``timing ticks N median_us M p99_us P q1_us A
q3_us B failed F`` (F: ticks whose QP TSID did not solve).

phasewalk's floating base is a composite joint (x, y, z, yaw, pitch, roll); the conversion to
TSID's free flyer is exact: position and rotation of the trunk frame, and its body-frame
spatial velocity.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pinocchio as pin
import tsid


def _composite() -> pin.JointModelComposite:
    base = pin.JointModelComposite()
    for joint in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
                  pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
        base.addJoint(joint)
    return base


def _read(path: str) -> tuple[np.ndarray, ...]:
    lines = open(path).read().split("\n")  # noqa: SIM115 - tiny file
    n = int(lines[0])
    gains = np.array(lines[1].split(), float)
    body = np.array([ln.split() for ln in lines[2:2 + n]], float).reshape(n, 53)
    return body, gains[:9], gains[9:18]


def main(argv: list[str]) -> int:
    urdf, states, rounds, mode = argv[1], argv[2], int(argv[3]), argv[4]
    half_length, half_width, mu = (float(x) for x in argv[5:8])
    body, kp, kd = _read(states)
    ours = pin.buildModelFromUrdf(urdf, _composite())
    ours_data = ours.createData()
    trunk_ours = ours.getFrameId("trunk")
    robot = tsid.RobotWrapper(urdf, [], pin.JointModelFreeFlyer(), False)
    model = robot.model()
    ankles = {0: "left_ankle", 1: "right_ankle"}
    samples = []
    failed = 0
    for r in range(rounds + 1):
        for row in body:
            stance = int(row[0])
            q_o, v_o = row[1:13], row[13:25]
            p, dp, ddp = row[25:34], row[34:43], row[43:52]
            pin.forwardKinematics(ours, ours_data, q_o, v_o)
            pin.updateFramePlacements(ours, ours_data)
            m = ours_data.oMf[trunk_ours]
            vel = pin.getFrameVelocity(ours, ours_data, trunk_ours, pin.LOCAL)
            q = np.concatenate([m.translation, pin.Quaternion(m.rotation).coeffs(), q_o[6:]])
            v = np.concatenate([vel.linear, vel.angular, v_o[6:]])
            form = tsid.InverseDynamicsFormulationAccForce("tsid", robot, False)
            form.computeProblemData(0.0, q, v)
            data = form.data()
            foot = ankles[stance]
            if mode == "point":
                contact = tsid.ContactPoint("contact", robot, foot, np.array([0., 0, 1]), mu,
                                            1.0, 1e4)
            else:
                corners = np.array([[half_length, half_length, -half_length, -half_length],
                                    [half_width, -half_width, half_width, -half_width],
                                    [0.0, 0.0, 0.0, 0.0]])
                contact = tsid.Contact6d("contact", robot, foot, corners, np.array([0., 0, 1]),
                                         mu, 1.0, 1e4)
            contact.setKp(np.full(contact.n_motion, kp[0]))
            contact.setKd(np.full(contact.n_motion, kd[0]))
            contact.setReference(robot.framePosition(data, model.getFrameId(foot)))
            form.addRigidContact(contact, 1e-5)
            hip = tsid.TaskSE3Equality("hip", robot, "trunk")
            hip.setKp(np.concatenate([kp[:3], kp[3:6]]))
            hip.setKd(np.concatenate([kd[:3], kd[3:6]]))
            ref = tsid.TrajectorySample(12, 6)
            rot = pin.rpy.rpyToMatrix(p[3], p[4], p[5])
            ref.value(np.concatenate([p[:3], rot.reshape(9, order="F")]))
            ref.derivative(np.concatenate([dp[:3], dp[3:6]]))
            ref.second_derivative(np.concatenate([ddp[:3], ddp[3:6]]))
            hip.setReference(ref)
            form.addMotionTask(hip, 1.0, 1, 0.0)
            swing = tsid.TaskSE3Equality("swing", robot, ankles[1 - stance])
            swing.setKp(np.concatenate([kp[6:9], np.zeros(3)]))
            swing.setKd(np.concatenate([kd[6:9], np.zeros(3)]))
            swing.setMask(np.array([1, 1, 1, 0, 0, 0], float))
            sref = tsid.TrajectorySample(12, 6)
            sref.value(np.concatenate([p[6:9], np.eye(3).reshape(9)]))
            sref.derivative(np.concatenate([dp[6:9], np.zeros(3)]))
            sref.second_derivative(np.concatenate([ddp[6:9], np.zeros(3)]))
            swing.setReference(sref)
            form.addMotionTask(swing, 1.0, 1, 0.0)
            solver = tsid.SolverHQuadProgFast("qp")
            solver.resize(form.nVar, form.nEq, form.nIn)
            t1 = time.perf_counter()
            hqp = form.computeProblemData(0.0, q, v)
            sol = solver.solve(hqp)
            form.getActuatorForces(sol)
            if r:
                samples.append(time.perf_counter() - t1)
                failed += sol.status != 0
    xs = np.sort(np.array(samples))
    print(f"timing ticks {len(xs)} median_us {1e6 * np.median(xs):.3f} "
          f"p99_us {1e6 * xs[int(0.99 * (len(xs) - 1))]:.3f} "
          f"q1_us {1e6 * xs[len(xs) // 4]:.3f} q3_us {1e6 * xs[(3 * len(xs)) // 4]:.3f} "
          f"failed {failed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
