"""Flows of issue 4, quasi-2D (periodic y, conftest.column_in_tank), CPU-sized.

1) Huppert (1982, J. Fluid Mech. 121:43) constant-area viscous gravity current, isothermal:
   started from the similarity solution at t0 (x_N = 0.3 m, A = 0.0146 m^2, lubrication velocity
   u = 3/2 (x / 5t) (2 z/h - z^2/h^2); lavastruct/validation/huppert.py), run to 2.5 t0 (the
   front advances 20%), dummy boundary particles. The front, the leading particle (+ dp/2), must
   be within 5% of x_N = 1.411 (g A^3 t / 3 nu)^(1/5) (issue 4); so must the front from the
   current's first moment (for the similarity profile h ~ (1 - (x/x_N)^2)^(1/3), x_bar = 0.4457
   x_N, a front from every particle). The height profile (particle volume smoothed by a Gaussian
   of 2 dp, against Huppert's smoothed alike) must be within 10% where it is at least 3 dp thick.
   Over dynamic boundary particles the same current runs too fast (leading particle +10.2%,
   nose at 1.7 x the similarity speed: the fluid rides on the wall gap), see huppert_scene.
2) Cooling shortens the flow: a lava column (VFT law, nu(1323 K) = 0.025 m^2/s, cap 0.1 m^2/s)
   collapses with and without heat loss; the test material's heat capacity is scaled down
   (c_p = 20 J/(kg K)) so that cooling acts within the 0.3 s simulated. The cooled front must
   trail the isothermal one at every sample and its advance be at least 20% shorter; no interior
   particle (farther than 2h from every hole larger than the lattice's, walls included) may be
   flagged as free surface by the detection of the cooling.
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

from conftest import DEVICE, column_in_tank, merge
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation import huppert as H
from lavastruct.validation.analytic import huppert_front

G = 9.81
DP = 0.01
NY = 6


def front(sim):
    return H.fronts(sim)[1]


def test_huppert_viscous_gravity_current(tmp_path):
    nu, A = 0.01, 0.0144
    sc, t0 = H.huppert_scene(DP, tmp_path, nu=nu, A=A, xN0=0.3, n_y=NY)
    sim = Simulation(scene_from_dict(sc), DEVICE)
    A_p = H.carried_area(sim, NY)  # the area the particles carry (lattice sampling of the profile)
    H.set_similarity_velocity(sim, t0, A, nu)
    t1 = 2.5 * t0
    while sim.time() + t0 < t1:
        sim.advance(20)
    t = sim.time() + t0
    xN_sph, lead = H.fronts(sim)
    xN_ref = huppert_front(t, A_p, nu)
    # height profile: particle volume smoothed by a Gaussian of sigma = 2 dp (particles sit in columns ~dp apart,
    # so a bin count jumps by whole columns; the smoothing removes that), against the similarity profile smoothed
    # by the same Gaussian; both mirrored through the wall x = 0
    sig = 2 * DP
    xq = np.arange(3 * sig, 0.8 * xN_ref, DP)
    xp = sim.state.x.numpy()[:sim.model.n_fluid, 0]
    h_sph, h_ref = H.smoothed_heights(xp, xq, sig, DP, NY * DP, xN_ref, t, A_p, nu)
    thick = h_ref >= 3 * DP
    herr = np.abs(h_sph[thick] / h_ref[thick] - 1)
    print(f"Huppert: t = {t:.3f} s ({sim.steps()} steps), x_N from the first moment {xN_sph:.4f} m vs {xN_ref:.4f} m "
          f"({xN_sph / xN_ref - 1:+.2%}); leading particle {lead:.4f} m ({lead / xN_ref - 1:+.1%}); "
          f"smoothed height profile max error {herr.max():.1%} over x = {xq[thick][0]:.2f}..{xq[thick][-1]:.2f} m")
    assert abs(lead / xN_ref - 1) < 0.05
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
    mu = sim.work.mu.numpy()[:nf]
    shorter = 1 - (cool[-1] - x0) / (iso[-1] - x0)
    print(f"cooling: isothermal fronts {np.round(iso, 3)}, cooled {np.round(cool, 3)} m; advance {shorter:.0%} "
          f"shorter; mean T {T.mean():.0f} K, mean mu {mu.mean():.0f} Pa s (T0 1323 K, mu0 59.4 Pa s)")
    # free-surface detection in the disordered flow: no flagged particle in the interior, walls included.
    # Interior = farther than one kernel support 2h from every void of the x-z section (the flow is y-invariant,
    # periodic over 6 rows): a void is a point of the tank section whose nearest particle, fluid or solid, is
    # farther than 0.75 dp (the square lattice leaves at most 0.71 dp: a void is a hole larger than the lattice's,
    # air above the surface or a cavity in the disordered flow)
    from scipy.spatial import cKDTree

    xs = sim.state.x.numpy()
    pts = np.unique(np.round(xs[:, [0, 2]], 6), axis=0)
    tree = cKDTree(pts)
    gx, gz = np.meshgrid(np.arange(0.0, 0.25, DP / 4), np.arange(0.0, 0.14, DP / 4), indexing="ij")
    grid = np.column_stack([gx.ravel(), gz.ravel()])
    void = grid[tree.query(grid)[0] > 0.75 * DP]
    x = xs[:nf]
    flagged = sim.work.extra["surface_area"].numpy()[:nf] > 0
    depth = cKDTree(void).query(x[:, [0, 2]])[0]
    interior = depth > 2 * sim.model.h
    top = depth < 0.75 * DP + 0.5 * DP  # the particles next to a void: the first layer
    print(f"  free surface: {flagged.sum()} of {nf} particles flagged; interior: {np.sum(flagged & interior)} of "
          f"{interior.sum()} flagged; first layer: {np.sum(flagged & top)} of {top.sum()} flagged")
    assert np.all(cool <= iso + 1e-9)
    assert shorter >= 0.20
    assert interior.sum() >= 40  # the check has particles to fail on (84 interior of 384 measured)
    assert not np.any(flagged & interior)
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
