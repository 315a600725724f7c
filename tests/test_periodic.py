"""Tests for cbopt.periodic: the alpha_b = +-pi/2 branch on a circling cycle.

References, independent of the module under test: the closed forms of the corrected
theorem (docs: theory, 'Periodic orbits'), the FULL unicycle model (`cbopt.simulate`, CasADi AD of
`CBModel.shape` along `CBModel.dynamics`), and numpy evaluations of eq. halfPiDynamics.
"""

import dataclasses
import itertools
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

from cbopt import cb_system, simulate, state_from_shape
from cbopt.equilibria import circling
from cbopt.errors import ParameterError
from cbopt.models import model_for
from cbopt.periodic import (
    Orbit,
    branch_dynamics_2d,
    centre,
    conserved_quantity,
    orbit_through,
    phase_portrait,
)

PI = math.pi
TIGHT = dict(rtol=1e-12, atol=1e-12)

# name -> (graph, alphas, branch label, sign of alpha_b); every non-branch agent is upstream
SYSTEMS = {
    "fig3b": ("1>2,2>1,3>1", (PI / 3, 2 * PI / 3, PI / 2), 3, 1),
    "fig3a": ("1>2,2>1,3>1", (-PI / 3, -2 * PI / 3, PI / 2), 3, 1),
    "fig2d": ("1>2,2>3,3>1,4>1", (PI / 3, 7 * PI / 12, PI / 12, PI / 2), 4, 1),
    "pursues_cycle_agent_2": ("1>2,2>3,3>1,4>2", (PI / 3, 7 * PI / 12, PI / 12, PI / 2), 4, 1),
    "chain": ("1>2,2>1,3>1,4>3", (PI / 4, 3 * PI / 4, 0.4, PI / 2), 4, 1),
    "mirror_centre": ("1>2,2>1,3>1", (-PI / 3, -2 * PI / 3, -PI / 2), 3, -1),
    "mirror_rotations": ("1>2,2>1,3>1", (PI / 3, 2 * PI / 3, -PI / 2), 3, -1),
}


def make(name):
    graph, alpha, label, sign = SYSTEMS[name]
    return cb_system(graph, alpha), label, sign


def reference_sin(system):
    return math.sin(system.alpha[system.graph.components[0].reference])


def full_state(system, label, theta0, rho0, rho_ref=1.0):
    """Cycle (and chain) at the circling equilibrium (theta = pi - alpha, rho ~ sin alpha)."""
    alpha = np.asarray(system.alpha)
    theta = np.pi - alpha
    rho = rho_ref * np.sin(alpha) / reference_sin(system)
    b = system.graph.index(label)
    theta[b], rho[b] = theta0, rho0 * rho_ref
    return state_from_shape(system, theta, rho)


def branch_track(traj, label):
    """theta_b and rho_b / rho_ref along a full-model trajectory."""
    g = traj.system.graph
    b, ref = g.index(label), g.components[0].reference
    return traj.theta[:, b], traj.rho[:, b] / traj.rho[:, ref]


def half_pi_rhs(theta, rho, alpha_ref, sign):
    """Paper eq. halfPiDynamics (mirror form for sign = -1), numpy."""
    return np.vstack([(sign + np.sin(theta)) / rho - 2 * np.sin(alpha_ref), -np.cos(theta)])


# ---------------------------------------------------------------- closed forms
def test_conserved_quantity_formulas():
    rng = np.random.default_rng(1)
    th, rt, a = rng.uniform(-PI, PI, 50), rng.uniform(0.05, 3, 50), rng.uniform(-PI, PI)
    e_plus = rt * (1 + np.sin(th)) - rt**2 * np.sin(a)
    e_minus = rt * (1 - np.sin(th)) + rt**2 * np.sin(a)
    np.testing.assert_allclose(conserved_quantity(th, rt, a), e_plus, rtol=0, atol=1e-15)
    np.testing.assert_allclose(conserved_quantity(th, rt, a, -1), e_minus, rtol=0, atol=1e-15)
    with pytest.raises(ParameterError, match="sign"):
        conserved_quantity(0.0, 1.0, a, sign=2)


@pytest.mark.parametrize("a", [PI / 3, 0.2, 2.9, -PI / 3, -1.2])
@pytest.mark.parametrize("sign", [1, -1])
def test_centre_closed_form(a, sign):
    c = centre(a, sign)
    if sign * math.sin(a) <= 0:
        assert c is None
        return
    assert c.theta == sign * PI / 2 and c.rho_tilde == pytest.approx(1 / abs(math.sin(a)))
    w = math.sqrt(2) * abs(math.sin(a))
    np.testing.assert_allclose(sorted(c.eigenvalues.imag), [-w, w], rtol=1e-15)
    assert c.period_tau == pytest.approx(2 * PI / w)
    assert c.energy == pytest.approx(float(conserved_quantity(c.theta, c.rho_tilde, a, sign)))


# ---------------------------------------------------------- reduced dynamics
@pytest.mark.parametrize("name", list(SYSTEMS))
def test_reduced_dynamics_are_eq_half_pi(name):
    system, label, sign = make(name)
    f = branch_dynamics_2d(system, label)
    assert f.name_in() == ["z"] and f.name_out() == ["z_dot"]
    assert branch_dynamics_2d(system, label) is f  # cached
    rng = np.random.default_rng(2)
    z = np.vstack([rng.uniform(-PI, PI, 500), rng.uniform(0.05, 3.0, 500)])
    got = np.asarray(f.map(500)(z))
    a_ref = system.alpha[system.graph.components[0].reference]
    want = half_pi_rhs(z[0], z[1], a_ref, sign)
    assert np.max(np.abs(got - want) / np.maximum(1, np.abs(want))) < 2e-15


@pytest.mark.parametrize("name", ["fig3b", "fig2d", "chain", "mirror_centre"])
def test_reduced_dynamics_match_full_model(name):
    """d(theta_b, rho_b/rho_ref)/d tau from AD of the full model's shape map."""
    system, label, _ = make(name)
    model = model_for(system.graph)
    x = ca.MX.sym("x", 3 * system.n)
    _, theta, rho = model.shape(x)
    xdot = model.dynamics(x, system.p)
    rates = ca.Function("rates", [x], [ca.jtimes(ca.vertcat(theta, rho), x, xdot)])
    b = system.graph.index(label)
    rho_ref = 1.7
    f = branch_dynamics_2d(system, label)
    rng = np.random.default_rng(3)
    for th0, r0 in zip(rng.uniform(-3, 3, 10), rng.uniform(0.2, 3, 10), strict=True):
        d = np.asarray(rates(full_state(system, label, th0, r0, rho_ref))).ravel()
        n = system.n
        want = rho_ref * np.array([d[b], d[n + b] / rho_ref])  # d/d tau = rho_ref d/dt
        np.testing.assert_allclose(np.asarray(f([th0, r0])).ravel(), want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["fig2d", "chain", "fig3a"])
def test_every_target_arc_term_is_two_sin_alpha_ref(name):
    system, label, _ = make(name)
    if name == "fig3a":  # the alpha_b = pi/2 branch is excluded by the printed premise
        system = system.without_agent(label)
    eq = circling(system)
    assert eq.exists
    alpha = np.asarray(system.alpha)
    arc = (np.sin(alpha) + np.sin(eq.theta)) / eq.rho_tilde
    np.testing.assert_allclose(arc, 2 * reference_sin(system), rtol=0, atol=1e-14)


def test_pursuing_another_cycle_agent_gives_the_same_dynamics():
    f1 = branch_dynamics_2d(*make("fig2d")[:2])
    f2 = branch_dynamics_2d(*make("pursues_cycle_agent_2")[:2])
    z = np.vstack([np.linspace(-3, 3, 40), np.linspace(0.1, 3, 40)])
    np.testing.assert_allclose(np.asarray(f1.map(40)(z)), np.asarray(f2.map(40)(z)), atol=2e-15)


@pytest.mark.parametrize("name", ["fig3b", "fig3a", "mirror_centre", "fig2d"])
def test_reverser_maps_the_field_to_minus_itself(name):
    system, label, _ = make(name)
    f = branch_dynamics_2d(system, label).map(300)
    rng = np.random.default_rng(4)
    z = np.vstack([rng.uniform(-PI, PI, 300), rng.uniform(0.05, 3.0, 300)])
    fz = np.asarray(f(z))
    pushed = np.diag([-1.0, 1.0]) @ np.asarray(f(np.vstack([PI - z[0], z[1]])))  # DF X(F^-1 z)
    np.testing.assert_allclose(pushed, -fz, rtol=0, atol=1e-13 * np.abs(fz).max())


@pytest.mark.parametrize("name", ["fig3b", "fig2d", "chain", "mirror_centre"])
def test_centre_eigenvalues_from_ad_jacobian(name):
    system, label, sign = make(name)
    s_ref = reference_sin(system)
    zc = [sign * PI / 2, 1 / abs(s_ref)]
    f = branch_dynamics_2d(system, label)
    z = ca.SX.sym("z", 2)
    jac = np.asarray(ca.Function("j", [z], [ca.jacobian(f(z), z)])(zc))
    assert np.abs(np.asarray(f(zc))).max() < 1e-14
    eig = np.linalg.eigvals(jac)
    w = math.sqrt(2) * abs(s_ref)
    np.testing.assert_allclose(eig.real, 0, atol=1e-14)
    np.testing.assert_allclose(sorted(eig.imag), [-w, w], rtol=1e-14)
    c = centre(system.alpha[system.graph.components[0].reference], sign)
    np.testing.assert_allclose([c.theta, c.rho_tilde], zc, rtol=1e-15)


# -------------------------------------------------------------- full model
@pytest.mark.parametrize(
    ("name", "theta0", "rho0", "rho_ref"),
    [
        ("fig3b", PI / 2, 0.6, 1.0),  # libration
        ("fig3b", 0.0, 2.5, 1.3),  # rotation (E < 0)
        ("fig3a", 0.3, 1.0, 1.0),  # rotation (sin alpha_1 < 0)
        ("fig2d", 1.0, 0.9, 1.0),  # Fig 2d, agent 4
        ("mirror_centre", -PI / 2, 0.7, 1.0),
        ("mirror_rotations", 0.5, 1.2, 1.0),
    ],
)
def test_energy_conserved_along_full_model(name, theta0, rho0, rho_ref):
    system, label, sign = make(name)
    x0 = full_state(system, label, theta0, rho0, rho_ref)
    traj = simulate(system, x0, np.linspace(0, 20 * rho_ref, 801), **TIGHT)
    assert traj.status == "success"
    th, rt = branch_track(traj, label)
    a_ref = system.alpha[system.graph.components[0].reference]
    energy = conserved_quantity(th, rt, a_ref, sign)
    assert abs(energy[0] - float(conserved_quantity(theta0, rho0, a_ref, sign))) < 1e-12
    assert np.max(np.abs(energy - energy[0])) < 1e-8
    wrong = conserved_quantity(th, rt, a_ref, -sign)  # the other sign's E is not conserved
    assert np.max(np.abs(wrong - wrong[0])) > 1e-2


def full_model_period(system, label, theta0, rho0, rho_ref, t_end):
    """Real-time period from zero crossings of cos(theta_b) in a long full-model run."""
    t = np.linspace(0, t_end, int(t_end / 0.005) + 1)
    traj = simulate(system, full_state(system, label, theta0, rho0, rho_ref), t, **TIGHT)
    assert traj.status == "success"
    th, _ = branch_track(traj, label)
    roots = CubicSpline(t, np.cos(th)).roots(extrapolate=False)
    k = (len(roots) - 1) // 2 * 2  # two crossings of theta = +-pi/2 per period
    return (roots[k] - roots[0]) / (k // 2)


@pytest.mark.parametrize(
    ("name", "theta0", "rho0", "kind"),
    [
        ("fig3b", PI / 2, 0.6, "libration"),
        ("fig3a", 0.3, 1.0, "rotation"),
        ("fig2d", 1.0, 1.6, "libration"),
    ],
)
def test_period_matches_long_full_model_run(name, theta0, rho0, kind):
    system, label, _ = make(name)
    rho_ref = 1.5
    orbit = orbit_through(system, label, theta0, rho0, rho_ref=rho_ref)
    assert orbit.success and orbit.kind == kind
    assert orbit.period_t == pytest.approx(rho_ref * orbit.period_tau, rel=1e-15)
    t_sim = full_model_period(system, label, theta0, rho0, rho_ref, 6.2 * orbit.period_t)
    assert abs(orbit.period_t - t_sim) < 1e-6


def libration_period_by_quadrature(energy, sigma):
    """2 x integral of d rho / |rho'| between the fixed-line crossings r1 < r2.

    With rho = c - h cos(phi) the square-root end singularities cancel:
    T/2 = int_0^pi rho / sqrt(sigma (E + sigma rho^2)) d phi (from E = const).
    """
    r1 = energy / (1 + math.sqrt(1 - sigma * energy))
    r2 = (1 + math.sqrt(1 - sigma * energy)) / sigma
    c, h = (r1 + r2) / 2, (r2 - r1) / 2

    def integrand(phi):
        rho = c - h * math.cos(phi)
        return rho / math.sqrt(sigma * (energy + sigma * rho**2))

    return 2 * quad(integrand, 0, PI, epsabs=1e-13, epsrel=1e-13)[0], r1, r2


@pytest.mark.parametrize("name", ["fig3b", "mirror_centre", "fig2d"])
@pytest.mark.parametrize("fraction", [0.05, 0.5, 0.95])
def test_libration_period_matches_quadrature(name, fraction):
    system, label, sign = make(name)
    sigma = sign * reference_sin(system)
    energy = fraction / sigma  # a fraction of the centre's E_c = 1/sigma
    t_quad, r1, r2 = libration_period_by_quadrature(energy, sigma)
    for rho0 in (r1, r2):  # start on the inner or the outer crossing of theta = sign pi/2
        o = orbit_through(system, label, sign * PI / 2, rho0)
        assert o.kind == "libration" and o.energy == pytest.approx(energy, abs=1e-14)
        assert abs(o.period_tau - t_quad) < 1e-8
        np.testing.assert_allclose(sorted(o.stats["crossing_rho"]), [r1, r2], atol=1e-9)


@pytest.mark.parametrize("name", ["fig3b", "mirror_centre", "fig2d"])
def test_small_amplitude_period_converges_to_linear(name):
    system, label, sign = make(name)
    s = abs(reference_sin(system))
    t_lin = 2 * PI / (math.sqrt(2) * s)
    errors = []
    for eps in (0.3, 0.1, 0.03, 0.01, 0.003):
        o = orbit_through(system, label, sign * PI / 2, (1 + eps) / s)
        assert o.success and o.kind == "libration"
        errors.append(abs(o.period_tau - t_lin))
    assert all(e2 < 0.2 * e1 for e1, e2 in itertools.pairwise(errors))  # ~ eps^2
    assert errors[-1] < 1e-5 * t_lin


# ------------------------------------------------------------ classification
def test_every_orbit_is_a_rotation_when_sin_alpha_ref_negative():
    system, label, _ = make("fig3a")
    assert centre(system.alpha[0]) is None
    rng = np.random.default_rng(5)
    for th0, r0 in zip(rng.uniform(-PI, PI, 8), rng.uniform(0.05, 3, 8), strict=True):
        o = orbit_through(system, label, th0, r0)
        assert o.success and o.kind == "rotation" and o.winding == 1  # theta' > 0
        assert o.energy > 0
        assert o.energy_drift < 1e-8 and o.stats["closure_error"] < 1e-8
        assert np.all(o.rho_tilde > 0)


def test_librations_and_rotations_split_by_energy():
    system, label, _ = make("fig3b")
    e_c = 1 / math.sin(PI / 3)
    rng = np.random.default_rng(6)
    seen = set()
    for th0, r0 in zip(rng.uniform(-PI, PI, 12), rng.uniform(0.1, 3, 12), strict=True):
        o = orbit_through(system, label, th0, r0)
        assert o.success, o.message
        expected = "libration" if 0 < o.energy < e_c else "rotation"
        assert o.kind == expected and o.winding == (0 if expected == "libration" else -1)
        assert o.energy_drift < 1e-8 and o.stats["closure_error"] < 1e-8
        seen.add(o.kind)
        if o.kind == "libration":  # never reaches theta = -pi/2
            assert np.all(np.sin(o.theta) > -1 + 1e-6)
    assert seen == {"libration", "rotation"}


@pytest.mark.parametrize(("name", "theta0"), [("fig3b", 0.4), ("fig3b", -2.5), ("fig2d", 2.0)])
def test_separatrix_collision_time(name, theta0):
    system, label, _ = make(name)
    s = reference_sin(system)
    rho0 = (1 + math.sin(theta0)) / s  # E = 0
    o = orbit_through(system, label, theta0, rho0)
    tau_c = ((theta0 + PI / 2) % (2 * PI)) / s
    assert o.kind == "separatrix" and o.period_tau == math.inf
    assert o.collision_tau == pytest.approx(tau_c, rel=1e-14)
    assert o.energy_drift < 1e-8
    # closed form along the separatrix: theta = theta0 - s tau, rho = (1 + sin theta)/s
    # (away from the collision, where an error dE in E grows as dE / (s rho))
    closed = (1 + np.sin(theta0 - s * o.tau)) / s
    far = closed > 0.05
    np.testing.assert_allclose(o.rho_tilde[far], closed[far], rtol=0, atol=1e-8)
    np.testing.assert_allclose(o.rho_tilde, closed, rtol=1e-4, atol=1e-8)
    # full model: the branch reaches the collision distance d at tau_c - acos(1 - s d)/s
    d = 0.02
    x0 = full_state(system, label, theta0, rho0)
    traj = simulate(system, x0, [0, tau_c + 1], collision_distance=d, **TIGHT)
    assert traj.status == "collision"
    assert set(traj.collision.agents) == {label, system.graph.target_of(label)}
    assert traj.collision.time == pytest.approx(tau_c - math.acos(1 - s * d) / s, abs=1e-6)


def test_orbit_result_is_frozen_and_closes():
    system, label, _ = make("fig2d")
    o = orbit_through(system, label, PI / 2, 1.5, samples=101)
    assert isinstance(o, Orbit) and o.kind == "libration"
    assert o.tau.shape == o.theta.shape == o.rho_tilde.shape == (101,)
    assert o.tau[-1] == pytest.approx(o.period_tau)
    assert o.crossings[0] == 0.0 and o.period_tau == pytest.approx(2 * o.crossings[1])
    assert abs(o.theta[-1] - o.theta[0]) < 1e-8 and abs(o.rho_tilde[-1] - o.rho_tilde[0]) < 1e-8
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.kind = "rotation"
    with pytest.raises(ValueError):
        o.theta[0] = 0.0


# --------------------------------------------------------------- portrait
@pytest.mark.parametrize("name", ["fig3a", "fig3b"])
def test_phase_portrait_data_for_figs_3_and_4(name):
    system, label, _ = make(name)
    pp = phase_portrait(system, label, n=15, orbits=4, samples=101)
    s = reference_sin(system)
    assert pp["dtheta"].shape == pp["drho"].shape == pp["energy"].shape == (15, 15)
    tt, rr = np.meshgrid(pp["theta"], pp["rho_tilde"])
    want = half_pi_rhs(tt.ravel(), rr.ravel(), system.alpha[0], 1)
    np.testing.assert_allclose(pp["dtheta"].ravel(), want[0], atol=1e-13)
    np.testing.assert_allclose(pp["drho"].ravel(), want[1], atol=1e-13)
    assert pp["nullclines"]["rho_dot_zero"] == (-PI / 2, PI / 2)
    null = pp["nullclines"]["theta_dot_zero"]
    f = branch_dynamics_2d(system, label)
    ok = np.isfinite(null["rho_tilde"]) & (null["rho_tilde"] > 1e-3)
    if s > 0:  # Fig 4: theta' = 0 on rho = (1 + sin theta)/(2 sin alpha_1)
        assert ok.sum() > 100
        z = np.vstack([null["theta"][ok], null["rho_tilde"][ok]])
        assert np.abs(np.asarray(f.map(z.shape[1])(z))[0]).max() < 1e-12
        assert pp["centre"] is not None and pp["separatrix"] is not None
        assert {o.kind for o in pp["orbits"]} == {"libration", "rotation"}
    else:  # Fig 3a: no nullcline, no centre, all rotations
        assert not ok.any() and pp["centre"] is None and pp["separatrix"] is None
        assert {o.kind for o in pp["orbits"]} == {"rotation"}
    for o in pp["orbits"]:
        assert o.success and o.energy_drift < 1e-8


def test_phase_portrait_with_given_starts():
    system, label, _ = make("fig2d")
    pp = phase_portrait(system, label, n=5, orbits=[(0.5, 1.0), (PI / 2, 2.8)], samples=51)
    assert [o.kind for o in pp["orbits"]] == ["libration", "rotation"]
    assert pp["label"] == 4 and pp["sign"] == 1


# -------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("graph", "alpha", "label", "match"),
    [
        ("1>2,2>1,3>1", (PI / 3, 2 * PI / 3, PI / 2 + 1e-9), 3, "alpha of agent 3"),
        ("1>2,2>1,3>1", (PI / 3, 2 * PI / 3, 0.3), 3, "pi/2"),
        ("1>2,2>3,3>1,4>1", (1.0, 0.8, 1.3, PI / 2), 4, "not circling"),
        ("1>2,2>1,3>1", (PI / 3, 2 * PI / 3, PI / 2), 2, "on the cycle"),
    ],
)
def test_invalid_setups_are_rejected(graph, alpha, label, match):
    system = cb_system(graph, alpha)
    for call in (
        lambda: branch_dynamics_2d(system, label),
        lambda: orbit_through(system, label, 0.0, 1.0),
        lambda: phase_portrait(system, label, n=3, orbits=0),
    ):
        with pytest.raises(ParameterError, match=match):
            call()


def test_alpha_tolerance_and_bad_starts():
    system = cb_system("1>2,2>1,3>1", (PI / 3, 2 * PI / 3, PI / 2 + 1e-13))
    assert orbit_through(system, 3, PI / 2, 1.0).success
    with pytest.raises(ParameterError, match="rho_tilde0 > 0"):
        orbit_through(system, 3, 0.0, -1.0)
    with pytest.raises(ValueError):
        orbit_through(system, 3, 0.0, 1.0, samples=1)
