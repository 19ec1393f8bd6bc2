"""Triple pendulum model (TPM) dynamics in CasADi symbolics (SPEC section 2).

Conventions (STYLEGUIDE): q = [ankle, knee, hip] relative angles, CCW in the x-z plane,
absolute link angles theta_i = q_1 + ... + q_i, ankle pinned at the origin. Point masses
at link midpoints plus a tiny rotational inertia per link (as in the MJCF).

Equations of motion from the Lagrangian T - V:
    D(q) qdd + H(q, qd) = tau,   H = C(q, qd) qd + G(q).
The ground's force on the robot is f = m (c_dd + g z_hat), c_dd = Jc qdd + Jcdot qd.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class TpmParams:
    """Plant parameters (SI units)."""

    lengths: tuple[float, float, float] = (0.5, 0.5, 0.6)  # shank, thigh, torso [m]
    masses: tuple[float, float, float] = (5.0, 5.0, 30.0)  # point masses at midpoints [kg]
    inertia: float = 1e-6  # rotational inertia about y per link [kg m^2]
    g: float = 9.81  # [m/s^2]
    tau_max: float = 250.0  # joint torque limit [N m]
    mu: float = 0.8  # foot friction coefficient
    d_max: float = 0.1  # virtual foot half length [m]
    q_min: tuple[float, float, float] = (0.2, 0.2, -2.0)  # joint limits [rad]
    q_max: tuple[float, float, float] = (1.8, 2.6, 0.6)
    h_nom: float = 0.9  # nominal COM height [m]

    @property
    def m_total(self) -> float:
        return float(sum(self.masses))


@dataclass
class TpmModel:
    """CasADi functions of the TPM. All take/return DM or SX/MX column vectors."""

    p: TpmParams
    D: ca.Function = field(repr=False)  # q -> 3x3 mass matrix
    H: ca.Function = field(repr=False)  # (q, qd) -> 3, C qd + G
    G: ca.Function = field(repr=False)  # q -> 3, gravity torques
    com: ca.Function = field(repr=False)  # q -> 2, COM [x, z]
    Jc: ca.Function = field(repr=False)  # q -> 2x3, COM Jacobian
    Jcdot_qd: ca.Function = field(repr=False)  # (q, qd) -> 2, d/dt(Jc) qd
    Jtorso: ca.Function = field(repr=False)  # q -> 2x3, torso COM position Jacobian
    points: ca.Function = field(repr=False)  # q -> 2x3 columns [knee, hip, head] positions
    com_torso: ca.Function = field(repr=False)  # q -> 2, torso COM position
    energy: ca.Function = field(repr=False)  # (q, qd) -> [T, V]
    fdyn: ca.Function = field(repr=False)  # (q, qd, tau) -> qdd
    grf: ca.Function = field(repr=False)  # (q, qd, qdd) -> [f_x, f_z]
    tau_id: ca.Function = field(repr=False)  # (q, qd, qdd) -> tau (inverse dynamics)


def build_model(p: TpmParams | None = None) -> TpmModel:
    """Build the symbolic TPM (SX) and wrap it in CasADi Functions."""
    p = p or TpmParams()
    q = ca.SX.sym("q", 3)
    qd = ca.SX.sym("qd", 3)
    qdd = ca.SX.sym("qdd", 3)
    tau = ca.SX.sym("tau", 3)
    l1, l2, l3 = p.lengths
    m = p.masses

    th = ca.vertcat(q[0], q[0] + q[1], q[0] + q[1] + q[2])  # absolute link angles
    u = [ca.vertcat(ca.cos(th[i]), ca.sin(th[i])) for i in range(3)]
    knee = l1 * u[0]
    hip = knee + l2 * u[1]
    head = hip + l3 * u[2]
    c = [0.5 * l1 * u[0], knee + 0.5 * l2 * u[1], hip + 0.5 * l3 * u[2]]
    mt = p.m_total
    com = (m[0] * c[0] + m[1] * c[1] + m[2] * c[2]) / mt

    # Kinetic energy: point masses plus rotational inertia of each link.
    thd = ca.jtimes(th, q, qd)
    T = 0
    for i in range(3):
        v = ca.jtimes(c[i], q, qd)
        T += 0.5 * m[i] * ca.dot(v, v) + 0.5 * p.inertia * thd[i] ** 2
    V = p.g * sum(m[i] * c[i][1] for i in range(3))

    D = ca.simplify(ca.hessian(T, qd)[0])
    G = ca.gradient(V, q)
    # Lagrange: d/dt(dT/dqd) - dT/dq + dV/dq = tau, with dT/dqd = D qd.
    Dqd = ca.mtimes(D, qd)
    Cqd = ca.mtimes(ca.jacobian(Dqd, q), qd) - ca.gradient(T, q)
    H = Cqd + G

    Jc = ca.jacobian(com, q)
    Jcdot_qd = ca.jtimes(ca.mtimes(Jc, qd), q, qd)
    ct = c[2]
    Jt = ca.jacobian(ct, q)

    qdd_fd = ca.solve(D, tau - H)
    f = mt * (ca.mtimes(Jc, qdd) + Jcdot_qd + ca.vertcat(0, p.g))
    tau_id = ca.mtimes(D, qdd) + H

    F = ca.Function
    return TpmModel(
        p=p,
        D=F("D", [q], [D]),
        H=F("H", [q, qd], [H]),
        G=F("G", [q], [G]),
        com=F("com", [q], [com]),
        Jc=F("Jc", [q], [Jc]),
        Jcdot_qd=F("Jcdot_qd", [q, qd], [Jcdot_qd]),
        Jtorso=F("Jtorso", [q], [Jt]),
        points=F("points", [q], [ca.horzcat(knee, hip, head)]),
        com_torso=F("com_torso", [q], [ct]),
        energy=F("energy", [q, qd], [ca.vertcat(T, V)]),
        fdyn=F("fdyn", [q, qd, tau], [qdd_fd]),
        grf=F("grf", [q, qd, qdd], [f]),
        tau_id=F("tau_id", [q, qd, qdd], [tau_id]),
    )


def nominal_stance(p: TpmParams | None = None) -> np.ndarray:
    """Exact nominal stance: torso vertical, COM at x = 0, z = h_nom, knee forward.

    With theta3 = pi/2 the COM conditions are linear in (cos, sin) of theta1 and theta2:
        a cos th1 + b cos th2 = 0,   a sin th1 + b sin th2 = M h - m3 l3 / 2 =: r
    so the COM of the two lower links lies at distance r on the vertical. Solved in closed
    form (law of cosines); the knee-forward branch has th1 < pi/2 < th2.
    """
    p = p or TpmParams()
    l1, l2, l3 = p.lengths
    m1, m2, m3 = p.masses
    a = m1 * l1 / 2 + (m2 + m3) * l1
    b = m2 * l2 / 2 + m3 * l2
    r = p.m_total * p.h_nom - m3 * l3 / 2
    # Vector sum a*u1 + b*u2 = (0, r): angle of a*u1 from the vertical by the law of cosines.
    cos_phi = (a * a + r * r - b * b) / (2 * a * r)
    phi = float(np.arccos(cos_phi))
    th1 = np.pi / 2 - phi  # shank leans forward (knee ahead of the ankle)
    # b*u2 = (0, r) - a*u1
    bx, bz = -a * np.cos(th1), r - a * np.sin(th1)
    th2 = float(np.arctan2(bz, bx))
    th3 = np.pi / 2
    return np.array([th1, th2 - th1, th3 - th2])


def impulse_velocity(model: TpmModel, q: np.ndarray, impulse_x: float) -> np.ndarray:
    """Joint velocity jump from rest for a horizontal impulse at the torso COM [N s]."""
    D = np.array(model.D(q))
    Jt = np.array(model.Jtorso(q))
    return np.linalg.solve(D, Jt.T @ np.array([impulse_x, 0.0]))


if __name__ == "__main__":
    mdl = build_model()
    qn = nominal_stance(mdl.p)
    print("q_nom =", qn, "deg", np.degrees(qn))
    print("com =", np.array(mdl.com(qn)).ravel(), "torso com =",
          np.array(mdl.com_torso(qn)).ravel())
    print("D =\n", np.array(mdl.D(qn)))
    print("G =", np.array(mdl.G(qn)).ravel())
