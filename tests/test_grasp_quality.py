"""Ferrari–Canny ε: known answers, force-closure boundaries, invariances, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from softgrasp.grasp_quality import (
    contact_wrenches,
    ferrari_canny_epsilon,
    soft_contact_torsion_mm,
)

TRI = np.array([[0.0, 0.0], [67.0, 0.0], [0.0, 67.0]])
TRI_G = TRI.mean(axis=0)


def face_face() -> tuple[np.ndarray, np.ndarray]:
    """Line through the centroid at 22.5°: leg x = 0 and hypotenuse, α = 22.5° at both."""
    u = np.array([math.cos(math.radians(22.5)), math.sin(math.radians(22.5))])
    c1 = TRI_G + u * (-TRI_G[0] / u[0])
    c2 = TRI_G + u * ((67.0 - TRI_G.sum()) / u.sum())
    return np.array([c1, c2]), np.array([[1.0, 0.0], [-1.0, -1.0]])


def vertex_face() -> tuple[np.ndarray, np.ndarray]:
    """Right-angle vertex to hypotenuse midpoint; the finger at the vertex presses along
    the line (a soft finger envelops the edge), so both normals lie on the line."""
    return np.array([[0.0, 0.0], [33.5, 33.5]]), np.array([[1.0, 1.0], [-1.0, -1.0]])


DISC_C = np.array([[30.0, 0.0], [-30.0, 0.0]])
DISC_N = np.array([[-1.0, 0.0], [1.0, 0.0]])


@pytest.mark.parametrize("mu", [0.1, 0.25, 0.5, 1.0, 2.0])
def test_planar_antipodal_disc_known_answer(mu: float) -> None:
    # Wrenches (∓1, ±μ, ±μ) form a tetrahedron whose inradius is μ/√(μ² + 2);
    # at μ = 1 it is the regular tetrahedron on alternate cube corners, 1/√3.
    eps = ferrari_canny_epsilon(DISC_C, DISC_N, mu, planar=True)
    assert eps == pytest.approx(mu / math.sqrt(mu * mu + 2), rel=1e-9)


def test_planar_antipodal_mu_one_is_inverse_sqrt3() -> None:
    assert ferrari_canny_epsilon(DISC_C, DISC_N, 1.0, planar=True) == pytest.approx(1 / math.sqrt(3))


def test_frictionless_contacts_are_not_force_closure() -> None:
    assert ferrari_canny_epsilon(DISC_C, DISC_N, 0.0, planar=True) == 0.0
    th = np.radians([90.0, 210.0, 330.0])
    c = 30 * np.c_[np.cos(th), np.sin(th)]
    # Three frictionless normals through the centre cannot resist a torque about it...
    assert ferrari_canny_epsilon(c, -c, 0.0, planar=True) == 0.0
    # ...with friction they can.
    assert ferrari_canny_epsilon(c, -c, 0.3, planar=True) > 0.0


@pytest.mark.parametrize("planar", [True, False])
def test_face_face_needs_mu_above_tan_alpha(planar: bool) -> None:
    # The line c1–c2 is 22.5° off both normals: force closure iff μ ≥ tan 22.5° = 0.414.
    c, n = face_face()
    for mu in (0.25, 0.40, 0.41):
        assert ferrari_canny_epsilon(c, n, mu, planar=planar, centroid_mm=TRI_G) == 0.0, mu
    for mu in (0.42, 0.5, 1.0):
        assert ferrari_canny_epsilon(c, n, mu, planar=planar, centroid_mm=TRI_G) > 0.0, mu


@pytest.mark.parametrize("planar", [True, False])
def test_vertex_face_is_force_closure_at_low_mu(planar: bool) -> None:
    c, n = vertex_face()
    assert ferrari_canny_epsilon(c, n, 0.25, planar=planar, centroid_mm=TRI_G) > 0.0


@pytest.mark.parametrize("planar", [True, False])
@pytest.mark.parametrize("grasp", [vertex_face, face_face])
def test_epsilon_grows_with_mu(planar: bool, grasp) -> None:
    c, n = grasp()
    eps = [ferrari_canny_epsilon(c, n, mu, planar=planar, centroid_mm=TRI_G)
           for mu in (0.1, 0.25, 0.42, 0.6, 1.0, 1.5)]
    assert all(b >= a for a, b in zip(eps, eps[1:])), eps
    assert eps[-1] > eps[0]


def test_3d_two_hard_contacts_cannot_resist_torque_about_their_line() -> None:
    # Point contacts with friction but no torsion: a spin about the line c1–c2 is free.
    assert ferrari_canny_epsilon(DISC_C, DISC_N, 1.0, torsional_mu=0.0) == 0.0


def test_3d_soft_antipodal_is_limited_by_torsion() -> None:
    # The only resistance to a spin about the line is torsion, at most γ/L per unit
    # total normal force; the ball touches that bound closely at μ = 1.
    gamma = 2.0
    eps = ferrari_canny_epsilon(DISC_C, DISC_N, 1.0, torsional_mu=gamma)
    assert 0.95 * gamma / 30.0 < eps <= gamma / 30.0 + 1e-12
    assert ferrari_canny_epsilon(DISC_C, DISC_N, 1.0, torsional_mu=2 * gamma) > eps


def test_default_torsion_is_the_soft_contact_model() -> None:
    assert soft_contact_torsion_mm(1.0, 4.0) == pytest.approx(3 * math.pi / 16 * 4.0)
    a = ferrari_canny_epsilon(DISC_C, DISC_N, 0.5)
    b = ferrari_canny_epsilon(DISC_C, DISC_N, 0.5, torsional_mu=soft_contact_torsion_mm(0.5))
    assert a == b > 0


def test_more_facets_never_lower_epsilon() -> None:
    # The 8 edges are a subset of the 16 (same phase), so the hull only grows.
    c, n = vertex_face()
    e8 = ferrari_canny_epsilon(c, n, 0.5, n_facets=8, centroid_mm=TRI_G)
    e16 = ferrari_canny_epsilon(c, n, 0.5, n_facets=16, centroid_mm=TRI_G)
    assert e16 >= e8 > 0


@pytest.mark.parametrize("planar", [True, False])
def test_scale_and_rigid_motion_invariance(planar: bool) -> None:
    c, n = vertex_face()
    gamma = 1.5
    e0 = ferrari_canny_epsilon(c, n, 0.5, gamma, centroid_mm=TRI_G, planar=planar)
    # Torques are divided by L, so scaling the grasp (and γ with it) changes nothing.
    e_scaled = ferrari_canny_epsilon(10 * c, n, 0.5, 10 * gamma, centroid_mm=10 * TRI_G,
                                     planar=planar)
    assert e_scaled == pytest.approx(e0, rel=1e-9)
    th = math.radians(37.0)
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    shift = np.array([120.0, -40.0])
    e_moved = ferrari_canny_epsilon(c @ rot.T + shift, n @ rot.T, 0.5, gamma,
                                    centroid_mm=TRI_G @ rot.T + shift, planar=planar)
    assert e_moved == pytest.approx(e0, rel=1e-6)


def test_wrench_shapes() -> None:
    w3 = contact_wrenches(DISC_C, DISC_N, 0.5, planar=True)
    assert w3.shape == (4, 3)
    w6 = contact_wrenches(DISC_C, DISC_N, 0.5, n_facets=8)
    assert w6.shape == (2 * (8 + 2), 6)
    np.testing.assert_allclose(w6[:8, 0], -1.0)  # unit normal force on every edge


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mu=-0.1), "mu"),
        (dict(mu=float("nan")), "mu"),
        (dict(mu=0.5, n_facets=2), "n_facets"),
        (dict(mu=0.5, torsional_mu=-1.0), "torsional_mu"),
        (dict(mu=0.5, length_scale_mm=0.0), "length scale"),
    ],
)
def test_bad_parameters_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ferrari_canny_epsilon(DISC_C, DISC_N, **kwargs)


def test_bad_arrays_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        ferrari_canny_epsilon(DISC_C, DISC_N[:1], 0.5)
    with pytest.raises(ValueError, match="zero vector"):
        ferrari_canny_epsilon(DISC_C, np.zeros((2, 2)), 0.5)
    with pytest.raises(ValueError, match="finite"):
        ferrari_canny_epsilon(np.array([[np.nan, 0.0], [1.0, 0.0]]), DISC_N, 0.5)
    with pytest.raises(ValueError, match="contacts_mm"):
        ferrari_canny_epsilon(np.zeros((2, 4)), np.zeros((2, 4)), 0.5)
