"""SPH building blocks as Warp functions: the Wendland C2 kernel, the Tait equation of state,
the Morris viscous pair coefficient, and the mirror rule of no-slip / Dirichlet walls.

Every pair term lives here once and is reused by the explicit force pass, the implicit
viscous operator and every effect that loops over neighbours; the neighbour loop itself
(periodic images, support test) is ``sph/neighbours.py``.
"""

from __future__ import annotations

import math

import warp as wp

FLUID = wp.constant(0)
BOUNDARY = wp.constant(1)

DIFFUSION_NONE = wp.constant(0)
DIFFUSION_MOLTENI = wp.constant(1)
DIFFUSION_FOURTAKAS = wp.constant(2)

AVG_ARITHMETIC = wp.constant(0)
AVG_HARMONIC = wp.constant(1)


@wp.struct
class SphParams:
    """Constants of one model, passed to every SPH kernel.

    h [m] smoothing length; support [m] = 2h; alpha_d [1/m^3] Wendland C2 normalisation
    21/(16 pi h^3); alpha_f [1/m^3] the same for the kernel gradient, times the lattice renormalisation
    (see ``lattice_gradient_factor``); eta2 [m^2] = 0.01 h^2 regularisation of the Morris term; rho0 [kg/m^3];
    B [Pa] Tait stiffness c0^2 rho0/gamma; gamma [-]; c0 [m/s]; delta [-] density diffusion;
    diffusion [-] DIFFUSION_*; visc_avg [-] AVG_*;
    visc_scale [-] lattice renormalisation of the Morris operator (see ``morris_lattice_factor``);
    gravity [m/s^2]; g_hydro [m/s^2] its part along non-periodic axes (sets the
    hydrostatic density of Fourtakas' diffusion); lo, hi [m] domain box;
    periodic [-] 1 per periodic axis; n_images [-] 1 or 27 (neighbours.image_shift); n_fluid [-] count of fluid
    particles (indices 0..n_fluid-1).
    """

    h: float
    support: float
    alpha_d: float
    alpha_f: float
    eta2: float
    rho0: float
    B: float
    gamma: float
    c0: float
    delta: float
    diffusion: int
    visc_avg: int
    visc_scale: float
    gravity: wp.vec3
    g_hydro: wp.vec3
    lo: wp.vec3
    hi: wp.vec3
    periodic: wp.vec3i
    n_images: int
    n_fluid: int


def wendland_alpha(h: float) -> float:
    """3D Wendland C2 normalisation 21 / (16 pi h^3) (Wendland 1995; Dehnen & Aly 2012, table 1)."""
    return 21.0 / (16.0 * math.pi * h**3)


@wp.func
def wendland_w(r: float, h: float, alpha_d: float):
    """W(r) = alpha_d (1 - q/2)^4 (2q + 1), q = r/h <= 2 [1/m^3] (q by the reciprocal of h: see wendland_f)."""
    q = r * (1.0 / h)
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    return alpha_d * t * t * t * t * (2.0 * q + 1.0)


@wp.func
def wendland_f(r: float, h: float, alpha_d: float):
    """F(r) = (1/r) dW/dr = -5 alpha_d (1 - q/2)^3 / h^2 [1/m^5], so grad_i W_ij = F r_ij.

    Written with the reciprocals 1/h and -5 alpha_d / h^2, which depend on h only: inlined into a neighbour
    loop they are computed once per particle, not once per pair (two divisions fewer per pair)."""
    q = r * (1.0 / h)
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    return (-5.0 * alpha_d / (h * h)) * (t * t * t)


@wp.func
def tait_pressure(rho: float, P: SphParams):
    """p = B ((rho/rho0)^gamma - 1) (Monaghan 1994, eq. 3.1)."""
    return P.B * (wp.pow(rho / P.rho0, P.gamma) - 1.0)


@wp.func
def tait_density(p: float, P: SphParams):
    """Inverse of the Tait equation: rho = rho0 (p/B + 1)^(1/gamma)."""
    return P.rho0 * wp.pow(wp.max(p / P.B + 1.0, 1.0e-6), 1.0 / P.gamma)


@wp.func
def sound_speed(rho: float, P: SphParams):
    """c = c0 (rho/rho0)^((gamma-1)/2), from c^2 = dp/drho of the Tait equation."""
    return P.c0 * wp.pow(wp.max(rho / P.rho0, 1.0e-3), 0.5 * (P.gamma - 1.0))


def _lattice(h_factor: float):
    import numpy as np

    h = h_factor
    n = int(math.ceil(2 * h)) + 1
    g = np.arange(-n, n + 1, dtype=float)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    r2 = (X**2 + Y**2 + Z**2).ravel()
    z = Z.ravel()
    m = (r2 > 0) & (r2 < 4 * h * h)
    q = np.sqrt(r2[m]) / h
    f = -5.0 * wendland_alpha(h) * (1 - q / 2) ** 3 / h**2
    return r2[m], z[m], f


def lattice_gradient_factor(h_factor: float) -> float:
    """Discrete SPH gradient of p = z (exactly 1) on a cubic lattice at h = h_factor dp:
    -sum_j V_j F(r_ij) z_ij^2 with the Wendland C2 kernel (0.979 at h = 1.3 dp). Uncorrected,
    a column at rest balances gravity with a pressure 2.1% above rho g d. Dividing the
    kernel gradient by it (``solver.lattice_renormalise``) is exact for a linear field on the
    initial lattice and keeps the pair forces antisymmetric (momentum is conserved)."""
    import numpy as np

    r2, z, f = _lattice(h_factor)
    return float(-np.sum(f * z**2))


def morris_lattice_factor(h_factor: float, eta2_factor: float = 0.01, grad_scale: float = 1.0) -> float:
    """Discrete Morris Laplacian of u = z^2/2 (exactly 1) on a cubic lattice at h = h_factor dp.

    With the Wendland C2 kernel it is 0.970 at h = 1.3 dp (2.1% from the lattice sum, 0.9%
    from eta^2 = 0.01 h^2): the operator under-estimates viscosity by 3%, so the steady
    Poiseuille velocity comes out 3% high. ``visc_scale = 1 / factor`` makes the operator exact
    for a quadratic field on the initial lattice (``solver.lattice_renormalise``), on top of
    the gradient renormalisation ``grad_scale``.
    """
    import numpy as np

    r2, z, f = _lattice(h_factor)
    f = f * grad_scale
    return float(np.sum(-2.0 * f * r2 / (r2 + eta2_factor * h_factor**2) * 0.5 * z**2))


@wp.func
def pair_viscosity(mu_i: float, mu_j: float, P: SphParams):
    """Pair viscosity of the Morris term [Pa s]: arithmetic or harmonic mean of mu_i, mu_j
    (P.visc_avg), times the lattice renormalisation P.visc_scale."""
    if P.visc_avg == AVG_HARMONIC:
        s = mu_i + mu_j
        if s <= 0.0:
            return 0.0
        return 2.0 * mu_i * mu_j / s * P.visc_scale
    return 0.5 * (mu_i + mu_j) * P.visc_scale


@wp.func
def morris_coefficient(mu_ij: float, m_j: float, rho_i: float, rho_j: float, f: float, r2: float, eta2: float):
    """K_ij >= 0 with a_i^visc = -sum_j K_ij (v_i - v_j) (Morris, Fox & Zhu 1997, eq. 8):

    a_i = sum_j m_j (mu_i + mu_j) / (rho_i rho_j) (r_ij . grad W_ij) / (r_ij^2 + eta^2) v_ij,
    with mu_i + mu_j = 2 mu_ij and r_ij . grad W_ij = F r_ij^2 (F < 0). [1/s]
    """
    return -2.0 * mu_ij * m_j * f * r2 / (rho_i * rho_j * (r2 + eta2))


@wp.func
def pressure_pair_force(m_i: float, m_j: float, p_i: float, rho_i: float, p_j: float, rho_j: float, grad: wp.vec3):
    """Force on i from j of the symmetric pressure term (Monaghan 1992, eq. 3.3) [N]:
    -m_i m_j (p_i/rho_i^2 + p_j/rho_j^2) grad_i W_ij; antisymmetric in i, j (grad_j W_ji = -grad_i W_ij)."""
    return -m_i * m_j * (p_i / (rho_i * rho_i) + p_j / (rho_j * rho_j)) * grad


@wp.func
def mirror_height(nrm: wp.vec3, depth: float, rij: wp.vec3):
    """d_f = n_i . (x_f - x_i) - d_i [m]: height above the wall surface of fluid particle f seen from wall
    particle i (r_ij = x_i - x_f, n_i the outward unit normal, d_i = depth the depth of i below the surface);
    Morris, Fox & Zhu (1997, sec. 3)."""
    return wp.dot(nrm, -rij) - depth


@wp.func
def mirror_ratio(depth: float, sw: float, sdw: float):
    """r_i = d_i / d~ capped at 4, d~ = sdw / sw = sum_f W d_f / sum_f W the mean height of the fluid
    neighbours above the surface (Morris, Fox & Zhu 1997, sec. 3: the velocity or temperature mirrored
    through the surface is v_w - r_i (v~ - v_w)); 1 without fluid (sw = 0) or with d~ <= 0."""
    ratio = float(1.0)
    if sw > 0.0:
        dm = sdw / sw
        if dm > 0.0:
            ratio = wp.min(depth / dm, 4.0)
    return ratio
