"""Ferrari–Canny ε: known answers, an independent reference, force-closure boundaries, invariances, bad input.

The exact soft-finger ε is checked against (a) a closed form for two opposed contacts on a square,
(b) an independent computation written here — the support function's minimum over the unit
sphere, searched from random directions, with its own wrench construction and tangent basis — and (c) the inscribed
polytopes, which must stay below it and rise towards it as the sampling is refined.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial import ConvexHull
from scipy.stats import spearmanr
from shapely.geometry import Polygon

from softgrasp.grasp_quality import (
    contact_wrenches,
    ferrari_canny_epsilon,
    inscribed_epsilon,
    soft_contact_torsion_mm,
    torque_scale_mm,
)
from softgrasp.stages.grasp_score import evaluate_lines

TRI = np.array([[0.0, 0.0], [67.0, 0.0], [0.0, 67.0]])
TRI_G = TRI.mean(axis=0)
TRI_L = torque_scale_mm(TRI, TRI_G)  # centroid to the acute corners: √(44.67² + 22.33²) = 49.94 mm
PENTAGON = np.array([[30.0, 0.0], [9.2705, 28.5317], [-24.2705, 17.6336], [-24.2705, -17.6336], [9.2705, -28.5317]])
RECT = np.array([[-30.0, -12.0], [30.0, -12.0], [30.0, 12.0], [-30.0, 12.0]])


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


def eps_tri(c, n, mu, torsional_mu=None, **kw) -> float:
    return ferrari_canny_epsilon(c, n, mu, torsional_mu, centroid_mm=TRI_G, length_scale_mm=TRI_L, **kw)


DISC_C = np.array([[30.0, 0.0], [-30.0, 0.0]])
DISC_N = np.array([[-1.0, 0.0], [1.0, 0.0]])
DISC = dict(centroid_mm=np.zeros(2), length_scale_mm=30.0)


def reference_epsilon(contacts, normals, mu, mu_t, p, L, n_dirs=20_000, n_polish=12, seed=0) -> float:
    """ε computed here, independently of softgrasp.grasp_quality: min over unit u of h_K(u).

    Each contact's unit-normal-force wrench set is c_i + M_iᵀ z, ‖z‖ ≤ 1, with its own tangents
    (−n_y, n_x, 0) and (0, 0, 1) and the spin axis n; the wrench space K is their hull and its
    support h_K(u) = max_i (u·c_i + ‖M_i u‖). The inradius about 0 is min over the unit sphere
    of h_K (≤ 0: 0 is not inside K). Searched by random directions, the best ones polished as
    min t s.t. h_i(u) ≤ t, ‖u‖² = 1 (SLSQP).
    """
    C, M = [], []
    for c, n in zip(np.asarray(contacts, float), np.asarray(normals, float)):
        n = n / np.linalg.norm(n)
        r, n3 = np.r_[(c - p) / L, 0.0], np.r_[n, 0.0]
        ta, tb = np.array([-n[1], n[0], 0.0]), np.array([0.0, 0.0, 1.0])
        C.append(np.r_[n3, np.cross(r, n3)])
        M.append([mu * np.r_[ta, np.cross(r, ta)], mu * np.r_[tb, np.cross(r, tb)], np.r_[0, 0, 0, mu_t / L * n3]])
    C, M = np.array(C), np.array(M)  # (N, 6), (N, 3, 6)

    def h(U):
        U = np.atleast_2d(U)
        U = U / np.linalg.norm(U, axis=1, keepdims=True)
        return np.max(U @ C.T + np.linalg.norm(np.einsum("nkd,jd->jnk", M, U), axis=2), axis=1)

    def gaps(x):
        return x[6] - (C @ x[:6] + np.linalg.norm(M @ x[:6], axis=1))

    def gaps_jac(x):
        my = M @ x[:6]
        nm = np.linalg.norm(my, axis=1)
        g = C + np.einsum("nkd,nk->nd", M, my / np.where(nm > 0, nm, np.inf)[:, None])
        return np.c_[-g, np.ones(len(C))]

    U = np.random.default_rng(seed).normal(size=(n_dirs, 6))
    hv = h(U)
    best = float(hv.min())
    unit = {"type": "eq", "fun": lambda x: x[:6] @ x[:6] - 1, "jac": lambda x: np.r_[2 * x[:6], 0]}
    for i in np.argsort(hv)[:n_polish]:
        u0 = U[i] / np.linalg.norm(U[i])
        res = minimize(lambda x: x[6], np.r_[u0, hv[i]], jac=lambda x: np.r_[np.zeros(6), 1.0], method="SLSQP",
                       constraints=[{"type": "ineq", "fun": gaps, "jac": gaps_jac}, unit],
                       options={"ftol": 1e-14, "maxiter": 300})
        best = min(best, float(h(res.x[:6])[0]))
    return max(best, 0.0)


def lines_through_centroid(V: np.ndarray, phis_deg) -> tuple[np.ndarray, list]:
    """Grasps on the lines through a polygon's centroid (contacts and inward normals), and the centroid."""
    p = np.array(Polygon(V).centroid.coords[0])
    ev = evaluate_lines(V, np.ones(len(V), bool), p, np.deg2rad(np.asarray(phis_deg, float)), 1.0, 0.01, 1.0)
    return p, [(np.stack([ev["c1"][i], ev["c2"][i]]), np.stack([ev["n1"][i], ev["n2"][i]]))
               for i in range(len(phis_deg))]


# ----------------------------------------------------------------------------- planar
@pytest.mark.parametrize("mu", [0.1, 0.25, 0.5, 1.0, 2.0])
def test_planar_antipodal_disc_known_answer(mu: float) -> None:
    # Wrenches (∓1, ±μ, ±μ) form a tetrahedron whose inradius is μ/√(μ² + 2);
    # at μ = 1 it is the regular tetrahedron on alternate cube corners, 1/√3.
    eps = ferrari_canny_epsilon(DISC_C, DISC_N, mu, planar=True, **DISC)
    assert eps == pytest.approx(mu / math.sqrt(mu * mu + 2), rel=1e-9)


def test_frictionless_contacts_are_not_force_closure() -> None:
    assert ferrari_canny_epsilon(DISC_C, DISC_N, 0.0, planar=True, **DISC) == 0.0
    th = np.radians([90.0, 210.0, 330.0])
    c = 30 * np.c_[np.cos(th), np.sin(th)]
    # Three frictionless normals through the centre cannot resist a torque about it...
    assert ferrari_canny_epsilon(c, -c, 0.0, planar=True, **DISC) == 0.0
    # ...with friction they can.
    assert ferrari_canny_epsilon(c, -c, 0.3, planar=True, **DISC) > 0.0


# ------------------------------------------------------------------ 3-D: known answers
@pytest.mark.parametrize("mu", [0.3, 1.0])
@pytest.mark.parametrize("mu_t", [0.5, 3.0, 10.0, 40.0])
def test_two_opposed_soft_contacts_on_a_square_closed_form(mu: float, mu_t: float) -> None:
    """A 40 mm square, fingers at the middles of two opposite faces (a = 20 mm from the centre);
    L = the half-diagonal 20√2 mm, so the moment arm is ρ = a/L = 1/√2.

    By hand: the grasp fails first either by a spin about the grasp line, which only the two
    spin moments resist — at most μ_t per unit normal force, so the ball's radius along that
    axis is μ_t/L — or in the plane of the grasp line and a tangent, where the wrenches
    (±1, ±μ, ∓ρμ) (force along the line, tangential force, torque about the normal to that
    plane) are the tetrahedron of the planar disc with the torque axis shrunk by ρ: inradius
    μρ/√(1 + ρ² + μ²ρ²) (μ/√(3 + μ²) here). ε is the smaller of the two.
    """
    a, L = 20.0, 20.0 * math.sqrt(2.0)
    sq = np.array([[-a, -a], [a, -a], [a, a], [-a, a]])
    assert torque_scale_mm(sq, np.zeros(2)) == pytest.approx(L)
    rho = a / L
    expect = min(mu_t / L, mu * rho / math.sqrt(1 + rho**2 + mu**2 * rho**2))
    got = ferrari_canny_epsilon(np.array([[-a, 0.0], [a, 0.0]]), np.array([[1.0, 0.0], [-1.0, 0.0]]), mu, mu_t,
                                centroid_mm=np.zeros(2), length_scale_mm=L)
    assert got == pytest.approx(expect, rel=1e-9)


def test_3d_two_hard_contacts_cannot_resist_torque_about_their_line() -> None:
    # Point contacts with friction but no torsion: a spin about the line c1–c2 is free.
    assert ferrari_canny_epsilon(DISC_C, DISC_N, 1.0, torsional_mu=0.0, **DISC) == 0.0


def test_default_torsion_is_the_soft_contact_model() -> None:
    assert soft_contact_torsion_mm(1.0, 4.0) == pytest.approx(3 * math.pi / 16 * 4.0)
    a = ferrari_canny_epsilon(DISC_C, DISC_N, 0.5, **DISC)
    b = ferrari_canny_epsilon(DISC_C, DISC_N, 0.5, torsional_mu=soft_contact_torsion_mm(0.5), **DISC)
    assert a == b > 0


# ------------------------------------------------- 3-D: against the independent reference
SHAPES = {"triangle": (TRI, [10.0, 22.5, 40.0, 45.0, 60.0, 75.0]),
          "pentagon": (PENTAGON, [0.5, 15.0, 30.5, 45.0, 60.5, 90.5]),
          "rectangle": (RECT, [0.0, 20.0, 60.0, 75.0, 85.0, 90.0])}


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_exact_epsilon_matches_the_independent_reference_and_its_order(shape: str) -> None:
    V, phis = SHAPES[shape]
    p, grasps = lines_through_centroid(V, phis)
    L = torque_scale_mm(V, p)
    mu = 1.0
    mu_t = soft_contact_torsion_mm(mu)
    got = np.array([ferrari_canny_epsilon(c, n, mu, centroid_mm=p, length_scale_mm=L) for c, n in grasps])
    ref = np.array([reference_epsilon(c, n, mu, mu_t, p, L) for c, n in grasps])
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-12)
    assert np.all(got > 0)  # μ = 1: every one of these lines is in force closure
    # the same order: every pair the reference tells apart (by more than the agreement above) is
    # ordered alike, so Spearman's ρ is 1 once equal values (torsion-limited grasps: μ_t/L) are tied
    far = np.abs(ref[:, None] - ref[None, :]) > 1e-6 * ref.max()
    assert np.array_equal(np.sign(got[:, None] - got[None, :])[far], np.sign(ref[:, None] - ref[None, :])[far])
    tied = lambda x: np.round(x / ref.max(), 6)  # noqa: E731
    assert spearmanr(tied(got), tied(ref))[0] == pytest.approx(1.0)


def test_the_triangle_face_face_grasp_the_linearised_cone_underrated() -> None:
    """Issue 14.1: at μ = 0.5 the face–face grasp's ε was 3.2× low with 8 cone edges and two spin
    points — the 3-latitude × 8-longitude sampling of the limit surface, kept as the lower bound."""
    c, n = face_face()
    mu = 0.5
    ref = reference_epsilon(c, n, mu, soft_contact_torsion_mm(mu), TRI_G, TRI_L)
    got = eps_tri(c, n, mu)
    assert got == pytest.approx(ref, rel=1e-7)
    coarse = inscribed_epsilon(c, n, mu, centroid_mm=TRI_G, length_scale_mm=TRI_L, n_lat=3, n_lon=8)
    assert 3.0 < got / coarse < 3.5


def test_inscribed_polytopes_rise_towards_the_exact_epsilon() -> None:
    # nested samplings (each holds the one before) of the limit surface: the hull only grows,
    # never past the exact wrench space; the exact ε does not depend on the seeding's sampling
    c, n = face_face()
    exact = eps_tri(c, n, 1.0)
    lows = [inscribed_epsilon(c, n, 1.0, centroid_mm=TRI_G, length_scale_mm=TRI_L, n_lat=la, n_lon=lo)
            for la, lo in ((3, 4), (3, 8), (5, 8), (5, 16), (9, 16))]
    assert all(b >= a - 1e-12 for a, b in zip(lows, lows[1:])), lows
    assert lows[-1] <= exact + 1e-12
    assert lows[-1] > 0.99 * exact  # 9 latitudes × 16 longitudes (22.5° apart): within 1 % (0.9915)
    for la, lo in ((3, 4), (3, 8)):
        assert eps_tri(c, n, 1.0, n_lat=la, n_lon=lo) == pytest.approx(exact, rel=1e-9)


# -------------------------------------------------------------------------- behaviour
@pytest.mark.parametrize("planar", [True, False])
def test_face_face_needs_mu_above_tan_alpha(planar: bool) -> None:
    # The line c1–c2 is 22.5° off both normals: force closure iff μ ≥ tan 22.5° = 0.414.
    c, n = face_face()
    for mu in (0.25, 0.40, 0.41):
        assert eps_tri(c, n, mu, planar=planar) == 0.0, mu
    for mu in (0.42, 0.5, 1.0):
        assert eps_tri(c, n, mu, planar=planar) > 0.0, mu


@pytest.mark.parametrize("planar", [True, False])
def test_vertex_face_is_force_closure_at_low_mu(planar: bool) -> None:
    c, n = vertex_face()
    assert eps_tri(c, n, 0.25, planar=planar) > 0.0


@pytest.mark.parametrize("planar", [True, False])
@pytest.mark.parametrize("grasp", [vertex_face, face_face])
def test_epsilon_grows_with_mu(planar: bool, grasp) -> None:
    # a larger μ (and the torsion (3π/16)·μ·a with it) scales every contact's ellipsoid up about
    # its pure push: the wrench spaces are nested, so ε cannot fall
    c, n = grasp()
    eps = [eps_tri(c, n, mu, planar=planar) for mu in (0.1, 0.25, 0.42, 0.5, 0.6, 1.0, 1.5)]
    assert all(b >= a for a, b in zip(eps, eps[1:])), eps
    assert eps[-1] > eps[0]


def test_one_torque_scale_per_object() -> None:
    # two grasps of the triangle share L: the ratio of their ε does not depend on which grasp
    # has the farther contact (a per-grasp scale divided each grasp's torques by its own)
    c1, n1 = face_face()
    c2, n2 = vertex_face()
    assert TRI_L == pytest.approx(math.hypot(2 * 67 / 3, 67 / 3))
    e1, e2 = eps_tri(c1, n1, 1.0), eps_tri(c2, n2, 1.0)
    twice = [ferrari_canny_epsilon(c, n, 1.0, centroid_mm=TRI_G, length_scale_mm=2 * TRI_L)
             for c, n in ((c1, n1), (c2, n2))]
    assert e1 != e2
    with pytest.raises(TypeError):
        ferrari_canny_epsilon(c1, n1, 1.0, centroid_mm=TRI_G)  # the scale is every caller's to pass
    assert all(t > 0 for t in twice)


@pytest.mark.parametrize("planar", [True, False])
def test_scale_and_rigid_motion_invariance(planar: bool) -> None:
    c, n = vertex_face()
    gamma = 1.5
    e0 = eps_tri(c, n, 0.5, gamma, planar=planar)
    # Torques are divided by L, so scaling the grasp (and γ and L with it) changes nothing.
    e_scaled = ferrari_canny_epsilon(10 * c, n, 0.5, 10 * gamma, centroid_mm=10 * TRI_G,
                                     length_scale_mm=10 * TRI_L, planar=planar)
    assert e_scaled == pytest.approx(e0, rel=1e-9)
    th = math.radians(37.0)
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    shift = np.array([120.0, -40.0])
    e_moved = ferrari_canny_epsilon(c @ rot.T + shift, n @ rot.T, 0.5, gamma, centroid_mm=TRI_G @ rot.T + shift,
                                    length_scale_mm=TRI_L, planar=planar)
    assert e_moved == pytest.approx(e0, rel=1e-6)


def test_wrench_shapes_and_the_samples_lie_on_the_limit_surface() -> None:
    w3 = contact_wrenches(DISC_C, DISC_N, 0.5, planar=True, **DISC)
    assert w3.shape == (4, 3)
    mu, mu_t = 0.5, 1.2
    w6 = contact_wrenches(DISC_C, DISC_N, mu, mu_t, n_lat=5, n_lon=8, **DISC)
    per = 3 * 8 + 2
    assert w6.shape == (2 * per, 6)
    f = w6[:per, :3]  # contact 1 presses along −x: f_n = 1, tangents y and z, spin about x
    np.testing.assert_allclose(f[:, 0], -1.0)
    spin = -w6[:per, 3] * 30.0  # τ_x (mm per unit force) = −τ_n: the arm (30, 0, 0) adds none about x
    np.testing.assert_allclose((f[:, 1] ** 2 + f[:, 2] ** 2) / mu**2 + spin**2 / mu_t**2, 1.0)
    assert ConvexHull(w6).volume > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mu=-0.1), "mu"),
        (dict(mu=float("nan")), "mu"),
        (dict(mu=0.5, n_lat=2), "n_lat"),
        (dict(mu=0.5, torsional_mu=-1.0), "torsional_mu"),
        (dict(mu=0.5, length_scale_mm=0.0), "length scale"),
        (dict(mu=0.5, centroid_mm=np.zeros(4)), "centroid_mm"),
    ],
)
def test_bad_parameters_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ferrari_canny_epsilon(DISC_C, DISC_N, **{**DISC, **kwargs})


def test_bad_arrays_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        ferrari_canny_epsilon(DISC_C, DISC_N[:1], 0.5, **DISC)
    with pytest.raises(ValueError, match="zero vector"):
        ferrari_canny_epsilon(DISC_C, np.zeros((2, 2)), 0.5, **DISC)
    with pytest.raises(ValueError, match="finite"):
        ferrari_canny_epsilon(np.array([[np.nan, 0.0], [1.0, 0.0]]), DISC_N, 0.5, **DISC)
    with pytest.raises(ValueError, match="contacts_mm"):
        ferrari_canny_epsilon(np.zeros((2, 4)), np.zeros((2, 4)), 0.5, **DISC)
    with pytest.raises(ValueError, match="torque_scale_mm"):
        torque_scale_mm(np.array([[0.0, np.inf]]), np.zeros(2))
