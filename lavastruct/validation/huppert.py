"""Huppert (1982, J. Fluid Mech. 121:43) constant-area 2D viscous gravity current, as a
quasi-2D scene (periodic in y) started from the similarity solution at t0; used by
tests/test_lava_flows.py (CPU size) and benchmarks/huppert_resolution.py (finer dp, GPU).

Similarity solution (eq. 2.16-2.17): x_N = eta_N (g A^3 t / (3 nu))^(1/5), eta_N = 1.411,
h = (3/10)^(1/3) (eta_N^2 - eta^2)^(1/3) (3 nu A^2 / (g t))^(1/5); lubrication velocity
u = 3/2 (x / 5t) (2 z/h - z^2/h^2) (depth-averaged u = x / (5 t), the similarity speed).

The front of a run (front_positions, on particle arrays: a Simulation's state or a result.h5 frame) is
what the test, the benchmark and the study metric ``huppert_front`` (lavastruct/study/metrics.py) all
measure; write_scene writes the scene as a TOML file (plus its mesh) for ``lavastruct study``, and
scene_reference reads Huppert's parameters back from such a scene.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

G = 9.81
ETA_N = 1.411
MOMENT = 0.375 / 0.8413  # x_bar / x_N: int s (1-s^2)^(1/3) ds / int (1-s^2)^(1/3) ds over [0, 1]


def similarity_height(x, t, A, nu):
    """h(x, t) [m] of the similarity solution (0 beyond x_N)."""
    s = (G * A**3 * t / (3 * nu)) ** 0.2
    eta = np.clip(np.asarray(x, float) / s, 0.0, ETA_N)
    return (0.3) ** (1 / 3) * (ETA_N**2 - eta**2) ** (1 / 3) * (3 * nu * A**2 / (G * t)) ** 0.2


def start_time(xN0, A, nu):
    """t0 [s] at which the similarity front is at xN0."""
    return (xN0 / ETA_N) ** 5 * 3 * nu / (G * A**3)


def huppert_scene(dp: float, workdir, nu=0.01, A=0.0144, xN0=0.3, n_y=6, c0=5.5, tank_width=0.45,
                  boundary_model="dummy") -> tuple[dict, float]:
    """(scene dict, t0): the similarity profile at t0 as a mesh fluid region (its convex-hull region,
    written to workdir/current.stl) against the wall x = 0 of a quasi-2D tank.

    Dummy boundary particles by default: over dynamic ones (Crespo et al. 2007) the fluid rides
    on a gap (a single-layer film sits at z = 1.2 dp instead of 0.5 dp), which makes films of a
    few particles too mobile: at dp = 0.01 m the nose then ran at 1.7 x the similarity speed
    and the leading particle 10.2% ahead of x_N (dummy: 1.1 x, 4.2%)."""
    import trimesh

    t0 = start_time(xN0, A, nu)
    wy = n_y * dp
    xs = np.linspace(0.0, xN0, 200)
    hs = similarity_height(xs, t0, A, nu)
    hs[-1] = 0.0
    pts = [[x, y, z] for y in (-0.5 * wy, 1.5 * wy) for x, hz in zip(xs, hs) for z in (hz, 0.0)]
    stl = Path(workdir) / "current.stl"
    trimesh.convex.convex_hull(np.array(pts)).export(stl)  # the profile is concave: its region is convex
    tank_h = float(hs[0] + 6 * dp)
    sc = {
        "name": "huppert",
        "gravity": [0.0, 0.0, -G],
        "domain": {"lo": [0.0, 0.0, 0.0], "hi": [tank_width, wy, tank_h], "periodic": ["y"]},
        "solver": {"dp": dp, "t_end": 10.0, "c0": c0, "boundary_model": boundary_model},
        "material": {"density": 1000.0, "viscosity": {"law": "constant", "nu": nu}},
        "fluid": [{"type": "mesh", "file": str(stl)}],
        "boundary": [{"type": "tank", "lo": [0.0, -1.0, 0.0], "hi": [tank_width, 2.0, tank_h],
                      "open_faces": ["+z", "-y", "+y"]}],
    }
    return sc, t0


def set_similarity_velocity(sim, t0, A, nu):
    """Fluid velocities of the lubrication profile at t0 (A: the area the particles carry)."""
    nf = sim.model.n_fluid
    x = sim.state.x.numpy()[:nf]
    h = np.maximum(similarity_height(x[:, 0], t0, A, nu), sim.model.dp)
    z = np.minimum(x[:, 2], h)
    v = sim.state.v.numpy()
    v[:nf, 0] = 1.5 * x[:, 0] / (5 * t0) * (2 * z / h - z**2 / h**2)
    sim.state.v.assign(v)


def area_carried(n_fluid: int, dp: float, width: float) -> float:
    """A [m^2] per unit width that n_fluid particles of volume dp^3 carry over the periodic width [m]."""
    return n_fluid * dp**3 / width


def carried_area(sim, n_y=6):
    """A [m^2] per unit width the particles carry (N_f dp^3 / W_y: the lattice sampling of the profile)."""
    return area_carried(sim.model.n_fluid, sim.model.dp, n_y * sim.model.dp)


def front_positions(x, active, dp: float, x_wall: float = 0.0) -> tuple[float, float]:
    """(x_N from the first moment x_bar / MOMENT, leading particle + dp/2) [m from the wall x_wall] of the
    active fluid particles: x (N, 3) fluid positions, active (N,) (None: all active)."""
    x = np.asarray(x, np.float64)[:, 0] - x_wall
    if active is not None:
        x = x[np.asarray(active) > 0]
    if not len(x):
        return math.nan, math.nan
    return float(x.mean()) / MOMENT, float(x.max() + dp / 2)


def fronts(sim) -> tuple[float, float]:
    """front_positions of a Simulation's current state."""
    nf = sim.model.n_fluid
    return front_positions(sim.state.x.numpy()[:nf], sim.state.active.numpy()[:nf], sim.model.dp)


def smoothed_heights(xp, xq, sig, dp, wy, xN, t, A, nu):
    """(h_sph, h_ref) at xq: particle volume smoothed by a Gaussian of sigma sig, against the
    similarity profile smoothed alike; both mirrored through the wall x = 0."""
    gauss = lambda d: np.exp(-0.5 * (d / sig) ** 2) / (sig * math.sqrt(2 * math.pi))  # noqa: E731
    h_sph = np.array([np.sum(gauss(q - xp) + gauss(q + xp)) for q in xq]) * dp**3 / wy
    xr = np.linspace(0.0, xN, 4000)
    hr = similarity_height(xr, t, A, nu)
    h_ref = np.array([np.trapezoid((gauss(q - xr) + gauss(q + xr)) * hr, xr) for q in xq])
    return h_sph, h_ref


def to_toml(sc: dict) -> str:
    """A scene dict (as huppert_scene builds it) as TOML: scalars, then tables, then arrays of tables."""
    from ..study.grid import toml_literal

    def is_tables(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)

    lines = [f"{k} = {toml_literal(v)}" for k, v in sc.items() if not isinstance(v, dict) and not is_tables(v)]
    for k, v in sc.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {toml_literal(vv)}" for kk, vv in v.items()]
    for k, v in sc.items():
        if is_tables(v):
            for item in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {toml_literal(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def write_scene(directory, dp: float = 0.01, nu: float = 0.01, A: float = 0.0144, xN0: float = 0.3,
                n_y: int = 6, t_factor: float = 2.5, name: str = "huppert.toml", **kw) -> Path:
    """Write ``directory/huppert.toml`` (and its mesh ``current.stl``, referenced relative to it): the scene
    of huppert_scene(dp, ...) started at rest (a scene file has one velocity per region, not the lubrication
    profile of set_similarity_velocity), run to t_end = (t_factor - 1) t0, i.e. to similarity time
    t_factor t0, with frames at 0 and t_end only. Its y width n_y dp is fixed by this dp: a study over
    solver.dp may use the dp values that divide it (periodic y). Returns the TOML path.

    The Huppert parameters (nu, A, t0) are not stored: scene_reference reads them back from the scene
    (viscosity, fluid mesh)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    sc, t0 = huppert_scene(dp, d, nu=nu, A=A, xN0=xN0, n_y=n_y, **kw)
    sc["fluid"][0]["file"] = "current.stl"
    t_end = (t_factor - 1.0) * t0
    sc["solver"]["t_end"] = t_end
    sc["output"] = {"interval": t_end, "checkpoint": False}
    head = (f"# Huppert (1982) viscous gravity current, written by lavastruct.validation.huppert.write_scene:\n"
            f"# the similarity profile at t0 = {t0:.6g} s (x_N = {xN0:g} m, A = {A:g} m^2, nu = {nu:g} m^2/s), at\n"
            f"# rest, against the wall x = 0; run to t_end = {t_end:.6g} s (similarity time {t_factor:g} t0).\n"
            f"# Periodic width {n_y * dp:g} m: solver.dp must divide it. Metric: lavastruct study --metric "
            f"huppert_front.\n")
    p = d / name
    p.write_text(head + to_toml(sc))
    return p


def scene_reference(scene) -> dict:
    """Huppert's parameters of a scene like write_scene's, read from the scene itself: nu (constant
    viscosity law), the wall x_wall = domain.lo[0], the periodic width W = the domain's y extent, and of the
    fluid at t = 0 (a y-prism: its mesh's volume / y extent, or boxes) the area A per unit width and the
    front x0; t0 = start_time(x0, A, nu), the similarity time of the initial profile. ValueError saying what
    is missing when the scene is not such a current (gravity along -z, periodic in y, constant viscosity)."""
    m, dom = scene.material, scene.domain
    if m.viscosity.law != "constant":
        raise ValueError(f"needs a constant viscosity (material.viscosity.law = 'constant'), got "
                         f"{m.viscosity.law!r}")
    nu = m.viscosity.nu if getattr(m.viscosity, "nu", None) else m.viscosity.mu / m.density
    g = np.asarray(scene.gravity, float)
    if not (g[2] < 0 and g[0] == 0 and g[1] == 0):
        raise ValueError(f"needs gravity along -z, got {list(g)}")
    if "y" not in dom.periodic:
        raise ValueError("needs a quasi-2D current periodic in y (domain.periodic with 'y')")
    if not scene.fluid:
        raise ValueError("needs a [[fluid]] region (the current at t = 0)")
    x_wall = float(dom.lo[0])
    area, x0 = 0.0, -math.inf
    for f in scene.fluid:
        if f.type == "box":
            area += (f.hi[0] - max(f.lo[0], x_wall)) * (f.hi[2] - f.lo[2])
            x0 = max(x0, f.hi[0] - x_wall)
        else:
            from ..build.solids import load_mesh
            import trimesh

            v, fc = load_mesh(f.file, f.scale, f.translate, "fluid.file")
            mesh = trimesh.Trimesh(v, fc, process=False)
            area += abs(float(mesh.volume)) / float(np.ptp(v[:, 1]))
            x0 = max(x0, float(v[:, 0].max()) - x_wall)
    nu = float(nu)
    return dict(nu=nu, A=area, x0=x0, t0=start_time(x0, area, nu), x_wall=x_wall,
                width=float(dom.hi[1] - dom.lo[1]))


def front_errors(x, active, t: float, dp: float, ref: dict) -> tuple[float, float, float]:
    """(leading-particle front / x_N - 1, first-moment front / x_N - 1, x_N [m]) of a frame at run time t
    of a scene with scene_reference ``ref``: x_N = huppert_front(t0 + t, A_p, nu) (analytic.huppert_front,
    Huppert 1982 eq. 2.17), A_p the area the frame's len(x) fluid particles carry (area_carried), the
    initial profile being the similarity solution at t0 (as tests/test_lava_flows.py measures it)."""
    from .analytic import huppert_front

    xN = huppert_front(ref["t0"] + t, area_carried(len(x), dp, ref["width"]), ref["nu"])
    xm, lead = front_positions(x, active, dp, ref["x_wall"])
    return lead / xN - 1, xm / xN - 1, xN
