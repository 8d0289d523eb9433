"""Pinocchio, built independently from the same URDF, as the numeric oracle.

The floating base is Pinocchio's composite root joint PX, PY, PZ, RZ, RY, RX, i.e. exactly our
coordinates (x, y, z, yaw, pitch, roll); the actuated joints are matched by name, never by
position, because Pinocchio orders them its own way.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin


def root_joint() -> pin.JointModelComposite:
    jm = pin.JointModelComposite()
    for j in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
              pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
        jm.addJoint(j)
    return jm


class Oracle:
    def __init__(self, urdf: str, coordinates: list[str], points: dict[str, dict] | None = None) -> None:
        self.model = pin.buildModelFromUrdf(str(urdf), root_joint())
        self.data = self.model.createData()
        self.coordinates = coordinates
        perm = list(range(6))
        self.q_slots = [(k, k, False) for k in range(6)]  # (our index, pinocchio idx_q, continuous?)
        for k, name in enumerate(coordinates[6:], start=6):
            jid = self.model.getJointId(name)
            assert jid < self.model.njoints, f"Pinocchio has no joint {name}"
            j = self.model.joints[jid]
            assert j.nv == 1
            perm.append(j.idx_v)
            self.q_slots.append((k, j.idx_q, j.nq == 2))  # continuous joints: q = (cos, sin)
        self.perm = np.array(perm)
        assert self.model.nv == len(coordinates)
        # one extra Pinocchio frame per named point (link frame composed with the point offset)
        self.point_frames: dict[str, tuple[int, np.ndarray]] = {}
        for name, d in (points or {}).items():
            fid = self.model.getFrameId(d["link"])
            assert fid < len(self.model.frames), f"Pinocchio has no frame for link {d['link']}"
            parent = self.model.frames[fid]
            placement = parent.placement * pin.SE3(np.eye(3), np.array(d.get("offset", [0, 0, 0]), float))
            new = self.model.addFrame(pin.Frame("pt_" + name, parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME))
            self.point_frames[name] = (new, np.array(d.get("world_offset", [0, 0, 0]), float))
        self.data = self.model.createData()

    def to_pin(self, x: np.ndarray) -> np.ndarray:
        """A velocity-like vector in Pinocchio's order."""
        out = np.zeros(self.model.nv)
        out[self.perm] = x
        return out

    def to_pin_q(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros(self.model.nq)
        for k, iq, continuous in self.q_slots:
            if continuous:
                out[iq:iq + 2] = np.cos(q[k]), np.sin(q[k])
            else:
                out[iq] = q[k]
        return out

    def from_pin_vec(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x)[self.perm]

    def from_pin_cols(self, M: np.ndarray) -> np.ndarray:
        return np.asarray(M)[:, self.perm]

    # ---------------------------------------------------------------- terms
    def D(self, q):
        M = pin.crba(self.model, self.data, self.to_pin_q(q))
        M = np.triu(M) + np.triu(M, 1).T
        return M[np.ix_(self.perm, self.perm)]

    def H(self, q, dq):
        return self.from_pin_vec(pin.nonLinearEffects(self.model, self.data, self.to_pin_q(q), self.to_pin(dq)))

    def G(self, q):
        return self.from_pin_vec(pin.computeGeneralizedGravity(self.model, self.data, self.to_pin_q(q)))

    def point(self, name, q, dq=None):
        """(position, rotation, 3 x n Jacobian, dJ dq) of a named point, world frame."""
        fid, woff = self.point_frames[name]
        qp = self.to_pin_q(q)
        vp = self.to_pin(dq if dq is not None else np.zeros(len(q)))
        pin.forwardKinematics(self.model, self.data, qp, vp, np.zeros(self.model.nv))
        pin.updateFramePlacements(self.model, self.data)
        pin.computeJointJacobians(self.model, self.data, qp)
        M = self.data.oMf[fid]
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return M.translation + woff, M.rotation.copy(), self.from_pin_cols(J), np.array(acc.linear)

    def com(self, q):
        qp = self.to_pin_q(q)
        c = pin.centerOfMass(self.model, self.data, qp)
        Jc = pin.jacobianCenterOfMass(self.model, self.data, qp)
        return np.array(c), self.from_pin_cols(Jc)

    def energy(self, q, dq):
        qp, vp = self.to_pin_q(q), self.to_pin(dq)
        T = pin.computeKineticEnergy(self.model, self.data, qp, vp)
        V = pin.computePotentialEnergy(self.model, self.data, qp)
        return T, V

    def momentum(self, q, dq):
        """Linear momentum and angular momentum about the world origin."""
        qp, vp = self.to_pin_q(q), self.to_pin(dq)
        h = pin.computeCentroidalMomentum(self.model, self.data, qp, vp)  # about the COM
        c = self.data.com[0]
        return np.array(h.linear), np.array(h.angular) + np.cross(c, h.linear)

    def total_mass(self) -> float:
        return float(sum(i.mass for i in self.model.inertias))

    # ---------------------------------------------------------------- contact
    def stacked(self, names, q, dq):
        Js, As = [], []
        for n in names:
            _, _, J, a = self.point(n, q, dq)
            Js.append(J)
            As.append(a)
        n = len(q)
        return (np.vstack(Js) if Js else np.zeros((0, n))), (np.concatenate(As) if As else np.zeros(0))

    def kkt_dynamics(self, names, q, dq, tau):
        """Numeric KKT solve [D -J^T; J 0][ddq; lam] = [tau - H; -dJ dq] on Pinocchio's terms."""
        D, H = self.D(q), self.H(q, dq)
        J, a = self.stacked(names, q, dq)
        n, k = D.shape[0], J.shape[0]
        K = np.block([[D, -J.T], [J, np.zeros((k, k))]])
        sol = np.linalg.solve(K, np.concatenate([tau - H, -a]))
        return sol[:n], sol[n:]

    def impulse_dynamics(self, names, q, dq):
        """Pinocchio's impulseDynamics (restitution 0): (dq_plus, impulse)."""
        J, _ = self.stacked(names, q, dq)
        Jp = np.zeros_like(J)
        Jp[:, self.perm] = J
        dq_plus = pin.impulseDynamics(self.model, self.data, self.to_pin_q(q), self.to_pin(dq), Jp, 0.0, 0.0)
        return self.from_pin_vec(dq_plus), np.array(self.data.impulse_c).copy()


def random_state(model, rng: np.random.Generator, speed: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, dq) inside the joint limits (base pitch away from the Euler singularity)."""
    n = model.n
    q = np.zeros(n)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    q[3] = rng.uniform(-np.pi, np.pi)
    q[4] = rng.uniform(-1.2, 1.2)
    q[5] = rng.uniform(-np.pi, np.pi)
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    q[6:] = rng.uniform(lo[6:], hi[6:])
    dq = rng.uniform(-speed, speed, n)
    return q, dq
