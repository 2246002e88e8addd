"""Step hooks of the lava effects (see :class:`lavastruct.solve.integrators.Extension`); each effect's
declaration (``EFFECT`` of its method module, ``runtime``) names its class.

HeatExtension (effect ``heat.temperature``): initial T per fluid region / solid, material
arrays (conductivity, solid heat capacity, mode); after the rates of each stage the conduction
(``heat.conduction_*``, after the mirrored temperature of fixed-temperature solids) and surface-cooling
(``heat.cooling_*``) rates; T* in ``predict`` and T^(n+1) in ``correct``; the thermal dt limit at stage 0
when conduction is on.
TemperatureViscosity (``rheology.vft`` / ``rheology.arrhenius``): mu from the stage's T before
the rates (lagged at the start of the stage). YieldViscosity (``rheology.papanastasiou1987``):
strain rate of the stage, then the regularised yield viscosity on top of the law's mu, with a constant
tau_y or Dragoni's (1989) tau_y(T) (per particle from the stage's T when heat is simulated, else once
at the fluid's initial temperature).
All arrays are allocated here, at construction; the hooks only launch kernels.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..model import constant_viscosity
from ..solve.integrators import Extension
from ..solve.threads import Private
from ..sph.kernels import lattice_gradient_factor
from . import cooling_radiation_convection as cool
from . import heat_cleary_monaghan1999 as cond
from . import rheology_arrhenius, rheology_vft, temperature, yield_papanastasiou1987, yield_stress_dragoni1989

MU_UNCAPPED = 1.0e30  # Pa s, "no cap" (float32-safe)


def viscosity_cap(scene) -> float:
    """min(mu_max, nu_max rho0) [Pa s]; MU_UNCAPPED when neither is set."""
    v = scene.material.viscosity
    caps = [MU_UNCAPPED]
    if v.mu_max > 0:
        caps.append(v.mu_max)
    if v.nu_max > 0:
        caps.append(v.nu_max * scene.material.density)
    return float(min(caps))


def initial_temperature(model) -> np.ndarray:
    """T [K] per particle: the fluid region's temperature (or heat.T_fluid), the solid's (or heat.T_ground)."""
    sc = model.scene
    T = np.empty(model.n, np.float32)
    for idx, r in enumerate(model.region):
        if r >= 0:
            t = sc.fluid[r].temperature
            T[idx] = t if t > 0 else sc.heat.T_fluid
        else:
            t = sc.boundary[-1 - r].temperature
            T[idx] = t if t > 0 else sc.heat.T_ground
    return T


def stage_temperature(solver, stage: int):
    """T [K] float32 (N,) of the stage: the step's state_in (instant n) or the Workspace's T_half (n*)."""
    return solver.state_in.extra["T"] if stage == 0 else solver.work.extra["T_half"]


def _per_particle(model, fluid_value, solid_value) -> np.ndarray:
    sc = model.scene
    reg = np.asarray(model.region)
    out = np.full(model.n, fluid_value(), np.float64)
    for b, cfg in enumerate(sc.boundary):
        out[reg == -1 - b] = solid_value(cfg)
    return out


class HeatExtension(Extension):
    def __init__(self, model, state, work):
        self.model, self.work = model, work
        sc, dev = model.scene, model.device
        h = sc.heat
        names = model.plan.names
        self.conduction = any(n.startswith("heat.conduction_") for n in names)
        self.cooling = any(n.startswith("heat.cooling_") for n in names)
        self.uses_thermal_dt = self.conduction
        T0 = initial_temperature(model)
        state.extra["T"].assign(T0)
        work.extra["T_half"].assign(T0)
        work.extra["dTdt"].zero_()
        mode = _per_particle(model, lambda: 0, lambda b: 1 if b.thermal == "fixed" else 2).astype(np.int32)
        self.mode = wp.array(mode, dtype=wp.int32, device=dev)
        self.T_fixed = wp.array(T0, dtype=float, device=dev)  # solids at fixed temperature keep these
        self.k = wp.array(_per_particle(model, lambda: h.k, lambda b: b.k).astype(np.float32), dtype=float, device=dev)
        self.rhoc = wp.array(_per_particle(model, lambda: 0.0, lambda b: b.density * b.cp).astype(np.float32),
                             dtype=float, device=dev)
        self.vol_solid = float(model.dp**3)
        s = sc.solver
        grad_scale = 1.0 / lattice_gradient_factor(s.h_factor) if s.lattice_renormalise else 1.0
        c_full, s_lat = cool.surface_lattice_constants(s.h_factor, grad_scale, h.surface_threshold)
        # lattice sums are for unit spacing: c is dimensionless, |grad c| scales as 1/dp
        self.c_cut = float(h.surface_threshold * c_full)
        self.inv_s_lat = float(1.0 / s_lat) if s_lat > 0 else 0.0

    def after_rates(self, solver, stage: int):
        m, w, h = self.model, self.work, self.model.scene.heat
        x, v, rho, p = solver.stage_arrays(stage)
        active = solver.state_in.active
        T = stage_temperature(solver, stage)
        if self.conduction:
            solver.rows.launch(cond.heat_wall_temperature, m.n,
                               inputs=[solver.nb, m.params, x, m.kind, active, self.mode, m.wall_nd, self.T_fixed,
                                       solver.wet], outputs=[T])
            solver.rows.launch(cond.heat_conduction_cleary_monaghan1999, m.n,
                               inputs=[solver.nb, m.params, x, rho, m.mass, m.kind, active, self.mode, T, self.k,
                                       self.rhoc, h.cp, self.vol_solid, 1 if stage == 0 else 0],
                               outputs=[w.extra["dTdt"], Private(w.dt_terms, "min")])
        if self.cooling:
            solver.rows.launch(cool.heat_surface_cooling, m.n,
                               inputs=[solver.nb, m.params, x, rho, m.mass, m.kind, active, T, h.cp, self.vol_solid,
                                       self.c_cut, self.inv_s_lat, h.emissivity, h.h_c, h.T_air,
                                       1 if self.conduction else 0],
                               outputs=[w.extra["surface_area"], w.extra["dTdt"]])

    def predict(self, solver):
        if self.conduction or self.cooling:
            m, w = self.model, self.work
            wp.launch(temperature.heat_predict, dim=m.n, device=m.device,
                      inputs=[w.dt, solver.state_in.extra["T"], w.extra["dTdt"]], outputs=[w.extra["T_half"]])

    def correct(self, solver):
        m, w = self.model, self.work
        if self.conduction or self.cooling:
            wp.launch(temperature.heat_correct, dim=m.n, device=m.device,
                      inputs=[w.dt, solver.state_in.extra["T"], w.extra["dTdt"]],
                      outputs=[solver.state_out.extra["T"]])
        else:  # T only sets the viscosity (VFT / Arrhenius): it is carried over unchanged
            wp.copy(solver.state_out.extra["T"], solver.state_in.extra["T"])


class TemperatureViscosity(Extension):
    """mu = law(T) (VFT or Arrhenius), capped."""

    def __init__(self, model, state, work):
        self.model, self.work = model, work
        v = model.scene.material.viscosity
        self.law = v.law
        self.cap = viscosity_cap(model.scene)
        if v.law == "vft":
            self.kernel = rheology_vft.rheology_vft
            self.args = [float(v.vft_A), float(v.vft_B), float(v.vft_C), self.cap]
        else:
            self.kernel = rheology_arrhenius.rheology_arrhenius
            self.args = [float(v.mu_ref), float(v.E_a / rheology_arrhenius.R_GAS), float(v.T_ref), self.cap]
        self.update(state.extra["T"])  # initial viscosity (construction time)

    def update(self, T):
        m = self.model
        wp.launch(self.kernel, dim=m.n, device=m.device, inputs=[T, m.kind, *self.args], outputs=[self.work.mu])

    def before_rates(self, solver, stage: int):
        self.update(stage_temperature(solver, stage))


def isothermal_fluid_temperature(scene) -> float:
    """T0 [K] of the fluid in a scene without a temperature field: the regions' temperature (or heat.T_fluid);
    the loader rejects regions at different temperatures for a temperature-dependent yield stress there."""
    temps = {r.temperature if r.temperature > 0 else scene.heat.T_fluid for r in scene.fluid}
    if len(temps) != 1:
        raise ValueError(f"isothermal scene with fluid regions at different temperatures {sorted(temps)}")
    return float(temps.pop())


class YieldViscosity(Extension):
    """mu = Papanastasiou(K = law viscosity, strain rate, tau_y), capped. tau_y is the constant yield_stress,
    or Dragoni (1989) tau_y(T): per particle from the stage's T when heat.temperature is active, else
    evaluated once here at the fluid's initial temperature (no temperature field is allocated)."""

    def __init__(self, model, state, work):
        self.model, self.work = model, work
        v = model.scene.material.viscosity
        self.K_const = float(constant_viscosity(model.scene)) if v.law == "constant" else 0.0
        n = 1.0 if v.yield_law == "bingham" else float(v.flow_index)
        tau_y, self.tau_law = float(v.yield_stress), yield_papanastasiou1987.TAU_CONSTANT
        law = [0.0, 0.0, 0.0]
        self.per_particle = False
        if v.yield_stress_law == "dragoni1989":
            law = [float(v.dragoni_b), float(v.dragoni_c), float(v.dragoni_T_liquidus)]
            if "heat.temperature" in model.plan.names:
                self.tau_law, self.per_particle = yield_papanastasiou1987.TAU_DRAGONI1989, True
            else:
                tau_y = yield_stress_dragoni1989.dragoni1989_yield_stress_host(
                    isothermal_fluid_temperature(model.scene), *law)
        self.args = [self.K_const, tau_y, n, float(v.regularisation), viscosity_cap(model.scene)]
        self.law_args = [int(self.tau_law), *law]

    def before_rates(self, solver, stage: int):
        m, w = self.model, self.work
        x, v, rho, p = solver.stage_arrays(stage)
        gd = w.extra["strain_rate"]
        T = stage_temperature(solver, stage) if self.per_particle else None
        solver.rows.launch(yield_papanastasiou1987.rheology_strain_rate, m.n,
                           inputs=[solver.nb, m.params, x, v, rho, m.mass, m.kind, solver.state_in.active],
                           outputs=[gd])
        wp.launch(yield_papanastasiou1987.rheology_papanastasiou1987, dim=m.n, device=m.device,
                  inputs=[gd, m.kind, *self.args, T, *self.law_args], outputs=[w.mu])

