"""Equations of motion generated from the Lagrangian by :mod:`dipcontrol.model.codegen`.

Do not edit: run ``python -m dipcontrol.model.codegen`` to regenerate (a test checks it is current).
Generated with SymPy 1.14.0.
"""

from numpy import cos, sin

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


def energy(p, x, xdot, theta1, theta1dot, theta2, theta2dot):
    """Kinetic and potential energy (T, V) in J."""
    M, m1, m2, L1, L2, l1, l2, J1, J2, g, b0, b1, b2 = p
    c0 = (1/2)*theta1dot**2
    c1 = (1/2)*theta2dot**2
    c2 = (1/2)*xdot**2
    c3 = cos(theta1)
    c4 = L1*m2
    c5 = c3*c4
    c6 = theta1dot*xdot
    c7 = c3*l1*m1
    c8 = l2*m2*cos(theta2)
    return (J1*c0 + J2*c1 + L1**2*c0*m2 + M*c2 + c0*l1**2*m1 + c1*l2**2*m2 + c2*m1 + c2*m2 + c4*l2*theta1dot*theta2dot*cos(theta1 - theta2) + c5*c6 + c6*c7 + c8*theta2dot*xdot, g*(c5 + c7 + c8),)


def points(p, x, theta1, theta2):
    """x, y of cart, com1, hinge2, com2, tip (m), flattened."""
    M, m1, m2, L1, L2, l1, l2, J1, J2, g, b0, b1, b2 = p
    c0 = sin(theta1)
    c1 = cos(theta1)
    c2 = L1*c0 + x
    c3 = L1*c1
    c4 = sin(theta2)
    c5 = cos(theta2)
    return (x, 0, c0*l1 + x, c1*l1, c2, c3, c2 + c4*l2, c3 + c5*l2, L2*c4 + c2, L2*c5 + c3,)


def residual_jacobian(p, x, xdot, theta1, theta1dot, theta2, theta2dot, xddot, theta1ddot, theta2ddot, u):
    """Row-major dR/dq (3x3), dR/dqd (3x3), dR/du (3) of R = M(q) qdd - F."""
    M, m1, m2, L1, L2, l1, l2, J1, J2, g, b0, b1, b2 = p
    c0 = L1*m2
    c1 = theta1dot**2
    c2 = cos(theta1)
    c3 = c1*c2
    c4 = l1*m1
    c5 = (c0 + c4)*sin(theta1)
    c6 = sin(theta2)
    c7 = cos(theta2)
    c8 = theta2dot**2
    c9 = l2*m2
    c10 = c2*g
    c11 = theta1 - theta2
    c12 = sin(c11)
    c13 = c12*theta2ddot
    c14 = c0*l2
    c15 = cos(c11)
    c16 = c12*theta1ddot
    c17 = c1*c15
    c18 = 2*theta1dot
    c19 = 2*theta2dot
    c20 = c12*c14
    return (0, -c0*c3 - c3*c4 - c5*theta1ddot, -c9*(c6*theta2ddot + c7*c8), 0, L1*c15*c8*l2*m2 - c0*c10 - c10*c4 - c13*c14 - c5*xddot, c14*(c13 - c15*c8), 0, -c14*(c16 + c17), c9*(L1*c16 + L1*c17 - c6*xddot - c7*g), b0, -c18*c5, -c19*c6*c9, 0, b1 + b2, -b2 + c19*c20, 0, -b2 - c18*c20, b2, -1, 0, 0,)
