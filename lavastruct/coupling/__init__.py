"""Two-way coupling of the fluid with rigid bodies simulated by Newton (effect ``coupling.newton``).

Importing this package registers the factory; Newton itself is imported only when the
factory runs, i.e. only for scenes with ``[[body]]`` tables.
"""

from ..solve.integrators import EXTENSIONS


def _factory(model, state):
    from .newton_coupling import NewtonCoupling

    return NewtonCoupling(model, state)


EXTENSIONS["coupling.newton"] = _factory
