"""Equations of motion generated from the Lagrangian by :mod:`dipcontrol.model.codegen`.

Do not edit: run ``python -m dipcontrol.model.codegen`` to regenerate (a test checks it is current).
Generated with SymPy 1.14.0.
CasADi backend: imported only by the trajectory optimiser, never by ``import dipcontrol``.
"""

from casadi import cos, sin

def mass_matrix(p, theta1, theta2):
    """Upper triangle (m11, m12, m13, m22, m23, m33) of M(q)."""
    M, m1, m2, L1, L2, l1, l2, J1, J2, g, b0, b1, b2 = p
    c0 = L1*m2
    return (M + m1 + m2, (c0 + l1*m1)*cos(theta1), l2*m2*cos(theta2), J1 + L1**2*m2 + l1**2*m1, c0*l2*cos(theta1 - theta2), J2 + l2**2*m2,)


def forcing(p, x, xdot, theta1, theta1dot, theta2, theta2dot, u):
    """Right-hand side F(q, qd, u) of M(q) qdd = F, as (F1, F2, F3)."""
    M, m1, m2, L1, L2, l1, l2, J1, J2, g, b0, b1, b2 = p
    c0 = theta1dot**2
    c1 = sin(theta1)
    c2 = c0*c1
    c3 = L1*m2
    c4 = l1*m1
    c5 = l2*theta2dot**2
    c6 = m2*sin(theta2)
    c7 = b2*theta2dot
    c8 = b2*theta1dot
    c9 = c1*g
    c10 = c3*sin(theta1 - theta2)
    return (-b0*xdot + c2*c3 + c2*c4 + c5*c6 + u, -b1*theta1dot - c10*c5 + c3*c9 + c4*c9 + c7 - c8, c0*c10*l2 + c6*g*l2 - c7 + c8,)
