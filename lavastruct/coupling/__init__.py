"""Two-way coupling of the fluid with rigid bodies simulated by Newton (effect ``coupling.newton``).

The effect is declared in ``effect.py`` (no Newton import there; the effect table,
lavastruct/effects.py ``TABLE``, points at it), which names
``lavastruct.coupling.newton_coupling:NewtonCoupling`` as the effect's runtime; that is imported (and
Newton with it) only when a scene has ``[[body]]`` tables.
"""
