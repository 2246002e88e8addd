"""Flows of issue 4, quasi-2D (periodic y, conftest.column_in_tank), CPU-sized.

1) Huppert (1982, J. Fluid Mech. 121:43) constant-area viscous gravity current, isothermal:
   started from the similarity solution at t0 (x_N = 0.3 m, A = 0.0146 m^2, lubrication velocity
   u = 3/2 (x / 5t) (2 z/h - z^2/h^2)), run to 2.5 t0 (the front advances 20%). The front is
   taken from the current's first moment: for the similarity profile
   h ~ (1 - (x/x_N)^2)^(1/3), x_bar = 0.4457 x_N, so x_N = x_bar / 0.4457 uses every particle;
   it must be within 5% of 1.411 (g A^3 t / 3 nu)^(1/5) (issue 4). The height profile
   (particle volume smoothed by a Gaussian of 2 dp, against Huppert's smoothed alike) must be
   within 10% where it is at least 3 dp thick (the free-surface film flux of this SPH is 6-8%
   high at 5-10 particles, measured; the flux goes as h^3, so h errs by a third of that). The tip of the SPH current
   is a blunt nose about 2 particles thick (the similarity profile thins to zero as
   (x_N - x)^(1/3)); its leading particle runs ahead of x_N (printed, not asserted; 12% at 3 t0
   in a measurement of the same set-up), so the max-x "front" is not the comparable quantity
   at this resolution.
2) Cooling shortens the flow: a lava column (VFT law, nu(1323 K) = 0.025 m^2/s, cap 0.1 m^2/s)
   collapses with and without heat loss; the test material's heat capacity is scaled down
   (c_p = 20 J/(kg K)) so that cooling acts within the 0.3 s simulated. The cooled front must
   trail the isothermal one at every sample and its advance be at least 20% shorter; no particle
   deeper than 2h below the free surface and more than 2 dp from a wall may be flagged as surface
   (the detection of the cooling); flagged particles next to the walls (dynamic-boundary gap)
   are printed.
3) A Bingham column (tau_y = 100 Pa, K = 10 Pa s, Papanastasiou m = 100 s, semi-implicit
   viscosity; 8 cm square) stops: its front speed over the last 0.1 s of 0.4 s is below 5% of its
   peak (measured: it stops at ~0.28 s), and the
   runout is below the perfect-plastic maximal spread L_f = (3 A / (2 sqrt(2 tau_y / rho g)))^(2/3)
   (shallow plastic slump, Nye 1951 / Liu & Mei 1989: a yield-stress current can stop anywhere
   its surface slope satisfies h |h_x| <= tau_y / (rho g); the profile at exactly that slope is
   the longest), while a Newtonian fluid would spread without bound.
"""

import math

import numpy as np
import trimesh

from conftest import DEVICE, column_in_tank, merge
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation.analytic import huppert_front

G = 9.81
ETA_N = 1.411
DP = 0.01
NY = 6


def similarity_height(x, t, A, nu):
    """Huppert 1982 eq. 2.16-2.17: h = (3/10)^(1/3) (eta_N^2 - eta^2)^(1/3) (3 nu A^2 / (g t))^(1/5)."""
    s = (G * A**3 * t / (3 * nu)) ** 0.2
    eta = np.clip(np.asarray(x, float) / s, 0.0, ETA_N)
    return (0.3) ** (1 / 3) * (ETA_N**2 - eta**2) ** (1 / 3) * (3 * nu * A**2 / (G * t)) ** 0.2


def front(sim):
    nf = sim.model.n_fluid
    x = sim.state.x.numpy()[:nf]
    act = sim.state.active.numpy()[:nf] > 0
    return float(x[act, 0].max() + DP / 2)


def test_huppert_viscous_gravity_current(tmp_path):
    nu, A, xN0 = 0.01, 0.0144, 0.3
    t0 = (xN0 / ETA_N) ** 5 * 3 * nu / (G * A**3)
    wy = NY * DP
    xs = np.linspace(0.0, xN0, 200)
    hs = similarity_height(xs, t0, A, nu)
    hs[-1] = 0.0
    pts = [[x, y, z] for y in (-0.5 * wy, 1.5 * wy) for x, hz in zip(xs, hs) for z in (hz, 0.0)]
    stl = tmp_path / "current.stl"
    trimesh.convex.convex_hull(np.array(pts)).export(stl)  # the profile is concave: its region is convex
    sc = column_in_tank(DP, 0.1, 0.1, hs[0] + 6 * DP, nu, n_y=NY, tank_width=0.45, solver={"c0": 5.5, "t_end": 10.0})
    sc["fluid"] = [{"type": "mesh", "file": str(stl)}]
    sim = Simulation(scene_from_dict(sc), DEVICE)
    nf = sim.model.n_fluid
    A_p = nf * DP**3 / wy  # the area the particles carry (lattice sampling of the profile)
    x = sim.state.x.numpy()[:nf]
    h = np.maximum(similarity_height(x[:, 0], t0, A, nu), DP)
    z = np.minimum(x[:, 2], h)
    v = sim.state.v.numpy()
    v[:nf, 0] = 1.5 * x[:, 0] / (5 * t0) * (2 * z / h - z**2 / h**2)
    sim.state.v.assign(v)
    t1 = 2.5 * t0
    while sim.time() + t0 < t1:
        sim.advance(20)
    t = sim.time() + t0
    x = sim.state.x.numpy()[:nf]
    moment = 0.375 / 0.8413  # int s (1-s^2)^(1/3) ds / int (1-s^2)^(1/3) ds over [0, 1]
    xN_sph = float(x[:, 0].mean()) / moment
    xN_ref = huppert_front(t, A_p, nu)
    # height profile: particle volume smoothed by a Gaussian of sigma = 2 dp (particles sit in columns ~dp apart,
    # so a bin count jumps by whole columns; the smoothing removes that), against the similarity profile smoothed
    # by the same Gaussian; both mirrored through the wall x = 0
    sig = 2 * DP
    xq = np.arange(3 * sig, 0.8 * xN_ref, DP)
    gauss = lambda d: np.exp(-0.5 * (d / sig) ** 2) / (sig * math.sqrt(2 * math.pi))  # noqa: E731
    xp = x[:, 0]
    h_sph = np.array([np.sum(gauss(q - xp) + gauss(q + xp)) for q in xq]) * DP**3 / wy
    xr = np.linspace(0.0, xN_ref, 4000)
    hr = similarity_height(xr, t, A_p, nu)
    h_ref = np.array([np.trapezoid((gauss(q - xr) + gauss(q + xr)) * hr, xr) for q in xq])
    thick = h_ref >= 3 * DP
    herr = np.abs(h_sph[thick] / h_ref[thick] - 1)
    print(f"Huppert: t = {t:.3f} s ({sim.steps()} steps), x_N from the first moment {xN_sph:.4f} m vs {xN_ref:.4f} m "
          f"({xN_sph / xN_ref - 1:+.2%}); leading particle {front(sim):.4f} m ({front(sim) / xN_ref - 1:+.1%}); "
          f"smoothed height profile max error {herr.max():.1%} over x = {xq[thick][0]:.2f}..{xq[thick][-1]:.2f} m")
    assert abs(xN_sph / xN_ref - 1) < 0.05
    assert herr.max() < 0.10, (h_sph[thick], h_ref[thick])


def lava_column(**extra):
    lava = {"density": 2350.0, "viscosity": {"law": "vft", "nu_max": 0.1}}
    sc = column_in_tank(DP, 0.08, 0.08, 0.12, 1.0, n_y=NY, tank_width=0.25, solver={"c0": 8.0, "t_end": 1.0})
    sc["material"] = lava
    return merge(sc, {"heat": {"cp": 20.0, **extra}})


def run_fronts(scene, t_end, samples):
    sim = Simulation(scene_from_dict(scene), DEVICE)
    out = []
    for k in range(1, samples + 1):
        while sim.time() < t_end * k / samples:
            sim.advance(10)
        out.append(front(sim))
    return sim, np.array(out)


def test_cooling_shortens_the_flow():
    t_end, x0 = 0.3, 0.08
    _, iso = run_fronts(lava_column(), t_end, 6)
    sim, cool = run_fronts(lava_column(conduction="cleary_monaghan1999", cooling="radiation_convection", k=50.0,
                                       h_c=100.0), t_end, 6)
    nf = sim.model.n_fluid
    T = sim.state.extra["T"].numpy()[:nf]
    mu = sim.state.mu.numpy()[:nf]
    shorter = 1 - (cool[-1] - x0) / (iso[-1] - x0)
    print(f"cooling: isothermal fronts {np.round(iso, 3)}, cooled {np.round(cool, 3)} m; advance {shorter:.0%} shorter; "
          f"mean T {T.mean():.0f} K, mean mu {mu.mean():.0f} Pa s (T0 1323 K, mu0 59.4 Pa s)")
    # free-surface detection in the disordered flow: no flagged particle deeper than 2h below the free surface
    # (top of its 2 dp column) unless within 2h of the front
    x = sim.state.x.numpy()[:nf]
    flagged = sim.state.extra["surface_area"].numpy()[:nf] > 0
    col = np.floor(x[:, 0] / (2 * DP)).astype(int)
    top = np.array([x[col == c, 2].max() for c in col])
    deep = (x[:, 2] < top - 2 * sim.model.h) & (x[:, 0] < cool[-1] - 2 * sim.model.h)
    # within 2 dp of the floor or the back wall, dynamic boundary particles leave a gap that lowers the kernel sum
    # of fluid particles too (measured: c down to 0.86 c_full); those are counted and printed, not asserted
    by_wall = (x[:, 2] < 2 * DP) | (x[:, 0] < 2 * DP)
    print(f"  free surface: {flagged.sum()} of {nf} particles flagged; deep inside: {np.sum(flagged & deep & ~by_wall)} "
          f"of {np.sum(deep & ~by_wall)}; deep and within 2 dp of a wall: {np.sum(flagged & deep & by_wall)} of "
          f"{np.sum(deep & by_wall)}")
    assert np.all(cool <= iso + 1e-9)
    assert shorter >= 0.20
    assert not np.any(flagged & deep & ~by_wall)
    assert T.mean() < 1323.0 and mu.mean() > 59.4


def test_bingham_flow_stops():
    tau, rho, K = 100.0, 1000.0, 10.0
    sc = column_in_tank(DP, 0.08, 0.08, 0.12, K / rho, n_y=NY, tank_width=0.2,
                        solver={"c0": 8.0, "t_end": 1.0, "scheme": "semi_implicit"})
    sc = merge(sc, {"material": {"viscosity": {"yield_law": "bingham", "yield_stress": tau, "regularisation": 100.0}}})
    t_end, n = 0.4, 8
    sim, fr = run_fronts(sc, t_end, n)
    dt = t_end / n
    speeds = np.diff(np.concatenate([[0.08], fr])) / dt
    A = sim.model.n_fluid * DP**3 / (NY * DP)
    L_f = (1.5 * A / math.sqrt(2 * tau / (rho * G))) ** (2 / 3)
    late = (fr[-1] - fr[-3]) / (2 * dt)
    print(f"Bingham: fronts {np.round(fr, 3)} m, peak speed {speeds.max():.3f} m/s, last 0.1 s {late:.4f} m/s; "
          f"runout {fr[-1]:.3f} m vs perfect-plastic maximal spread {L_f:.3f} m")
    assert late < 0.05 * speeds.max()
    assert fr[-1] < L_f
