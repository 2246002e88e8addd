"""Declarations of the core SPH terms, one module per published method (the effect table,
lavastruct/effects.py ``TABLE``, maps each effect name to its module's ``EFFECT``).

These modules hold declarations only (reference, reads, writes, kernels, fields, the scene predicate)
and say, in their docstring, which kernel or function implements the term and its equation; the Warp
code itself stays where it is compiled (sph/fluid.py, sph/kernels.py, sph/neighbours.py,
sph/viscous_implicit.py, solve/). No module here imports Warp.

  continuity_monaghan1992.py           continuity equation
  eos_tait.py                          Tait equation of state
  pressure_symmetric_monaghan1992.py   symmetric pressure gradient
  gravity.py                           body acceleration
  density_diffusion_molteni2009.py     delta-SPH density diffusion
  density_diffusion_fourtakas2019.py   density diffusion less its hydrostatic part
  viscosity_morris1997.py              Morris laminar viscosity (explicit)
  viscosity_implicit_zago2018.py       the implicit viscous solve of the semi-implicit scheme
  boundary_dynamic_crespo2007.py       dynamic boundary particles
  boundary_dummy_adami2012.py          dummy boundary particles (pressure extrapolated from the fluid)
  noslip.py                            the two no-slip rules (Adami 2012, Morris 1997), EFFECTS
  periodic.py                          periodic axes
  scheme_explicit.py                   GPUSPH explicit predictor-corrector
  scheme_semi_implicit_zago2018.py     GPUSPH semi-implicit predictor-corrector
"""
