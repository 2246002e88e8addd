"""Two-way coupling of the fluid with rigid bodies simulated by Newton (effect ``coupling.newton``).

The effect table (lavastruct/effects.py) names ``lavastruct.coupling.newton_coupling:NewtonCoupling``
as the effect's runtime; it is imported (and Newton with it) only when a scene has ``[[body]]``
tables.
"""
