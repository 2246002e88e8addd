"""Lava physics: temperature, heat transfer, cooling and temperature- / strain-rate-dependent viscosity.

One module per published method, each declaring its effect (``EFFECT``, named in the effect table
lavastruct/effects.py ``TABLE``, imported when a plan is resolved) next to its kernels. The step hooks
(``extension.py``, named by each declaration's ``runtime``) are imported only when a scene activates a
``heat.*`` or ``rheology.*`` effect (see :func:`lavastruct.effects.lava_effects`,
:func:`lavastruct.effects.runtime_class`). The modules:

  rheology_vft.py                  Vogel-Fulcher-Tammann law (GPUSPH lava test constants)
  rheology_arrhenius.py            Arrhenius law
  yield_papanastasiou1987.py       Bingham / Herschel-Bulkley with Papanastasiou regularisation
  yield_stress_dragoni1989.py      temperature-dependent yield strength tau_y(T) (Dragoni 1989)
  heat_cleary_monaghan1999.py      SPH conduction, harmonic-mean conductivity
  cooling_radiation_convection.py  free-surface radiation + convection, colour-gradient area
  temperature.py                   the temperature field, predictor-corrector of T
  extension.py                     the step hooks (Extension subclasses)
"""
