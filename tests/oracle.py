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
    """Pinocchio built from the same URDF.  `mimic` (joint -> {joint, multiplier, offset}) are
    the model's mimic joints: Pinocchio keeps them as independent joints and the oracle applies
    the constraint theta = G q + c itself (G constant), so D = G^T M G, H = G^T h(theta, G dq),
    J = J_full G; `floating_base=False` builds Pinocchio's fixed-base model."""

    def __init__(self, urdf: str, coordinates: list[str], points: dict[str, dict] | None = None,
                 floating_base: bool = True, mimic: dict | None = None) -> None:
        self.floating_base = floating_base
        self.model = (pin.buildModelFromUrdf(str(urdf), root_joint()) if floating_base
                      else pin.buildModelFromUrdf(str(urdf)))
        self.coordinates = coordinates
        mimic = mimic or {}
        index = {c: k for k, c in enumerate(coordinates)}
        nv = self.model.nv
        self.Gm = np.zeros((nv, len(coordinates)))  # theta_dot = Gm dq
        self.q_slots = []  # (pinocchio idx_q, continuous?, coordinate, multiplier, offset)
        nb = 6 if floating_base else 0
        for k in range(nb):
            self.Gm[k, k] = 1.0
            self.q_slots.append((k, False, k, 1.0, 0.0))
        perm = list(range(nb))
        for jid in range(1 if not floating_base else 2, self.model.njoints):
            name = self.model.names[jid]
            j = self.model.joints[jid]
            assert j.nv == 1, f"joint {name} has {j.nv} DOF"
            if name in index:
                k, m, o = index[name], 1.0, 0.0
            else:
                assert name in mimic, f"Pinocchio joint {name} is neither a coordinate nor a mimic joint"
                k, m, o = index[mimic[name]["joint"]], mimic[name]["multiplier"], mimic[name]["offset"]
            self.Gm[j.idx_v, k] = m
            self.q_slots.append((j.idx_q, j.nq == 2, k, m, o))
        seen = {name: self.model.joints[self.model.getJointId(name)].idx_v
                for name in coordinates[nb:] if self.model.existJointName(name)}
        assert len(seen) == len(coordinates) - nb, "Pinocchio lacks some coordinates"
        perm += [seen[c] for c in coordinates[nb:]]
        self.perm = np.array(perm)
        assert self.model.nv == len(coordinates) + len(mimic)
        # one extra Pinocchio frame per named point (link frame composed with the point offset)
        self.point_frames: dict[str, tuple[int, np.ndarray]] = {}
        for name, d in (points or {}).items():
            fid = self.model.getFrameId(d["link"], pin.FrameType.BODY)  # a joint may share the name
            assert fid < len(self.model.frames), f"Pinocchio has no frame for link {d['link']}"
            parent = self.model.frames[fid]
            placement = parent.placement * pin.SE3(np.eye(3), np.array(d.get("offset", [0, 0, 0]), float))
            new = self.model.addFrame(pin.Frame("pt_" + name, parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME))
            self.point_frames[name] = (new, np.array(d.get("world_offset", [0, 0, 0]), float))
        self.data = self.model.createData()

    def to_pin(self, x: np.ndarray) -> np.ndarray:
        """A velocity-like vector in Pinocchio's order (mimic joints follow their masters)."""
        return self.Gm @ np.asarray(x, dtype=float)

    def to_pin_q(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros(self.model.nq)
        for iq, continuous, k, m, o in self.q_slots:
            theta = m * q[k] + o
            if continuous:
                out[iq:iq + 2] = np.cos(theta), np.sin(theta)
            else:
                out[iq] = theta
        return out

    def from_pin_vec(self, x: np.ndarray) -> np.ndarray:
        """Our coordinates' entries of a velocity-like Pinocchio vector."""
        return np.asarray(x)[self.perm]

    def reduce_force(self, x: np.ndarray) -> np.ndarray:
        """G^T x: a generalised force of the full model in our coordinates."""
        return self.Gm.T @ np.asarray(x)

    def from_pin_cols(self, M: np.ndarray) -> np.ndarray:
        """J_full G: Jacobian columns in our coordinates."""
        return np.asarray(M) @ self.Gm

    # ---------------------------------------------------------------- terms
    def D(self, q):
        M = pin.crba(self.model, self.data, self.to_pin_q(q))
        M = np.triu(M) + np.triu(M, 1).T
        return self.Gm.T @ M @ self.Gm

    def H(self, q, dq):
        return self.reduce_force(pin.nonLinearEffects(self.model, self.data, self.to_pin_q(q), self.to_pin(dq)))

    def G(self, q):
        return self.reduce_force(pin.computeGeneralizedGravity(self.model, self.data, self.to_pin_q(q)))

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
        """Mass of the moving bodies (Pinocchio keeps what is welded to a fixed base in the universe)."""
        return float(sum(i.mass for i in self.model.inertias[0 if self.floating_base else 1:]))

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
    nb = 6 if getattr(model, "floating_base", True) else 0
    if nb:
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        q[3] = rng.uniform(-np.pi, np.pi)
        q[4] = rng.uniform(-1.2, 1.2)
        q[5] = rng.uniform(-np.pi, np.pi)
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    q[nb:] = rng.uniform(lo[nb:], hi[nb:])
    dq = rng.uniform(-speed, speed, n)
    return q, dq
