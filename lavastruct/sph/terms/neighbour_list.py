"""The neighbour list of a stage (``solver.neighbour_list``): the hash grid is queried once per particle
and stage, and every pair kernel of the stage reads the list row of its centre instead of querying again
(a Verlet list without a skin, Verlet 1967, Phys. Rev. 159:98; GPUSPH also sums over a stored neighbour
list, Herault, Bilotta & Dalrymple 2010, J. Hydraul. Res. 48:74). A row keeps the query's candidates within
the support, in the query's order, so every sum folds the same pairs in the same order as the query path:
the results are bit-identical with the list on and off.

Kernels (lavastruct/sph/neighbours.py): ``neighbour_list`` (the rows of the active fluid particles; it also
marks the wet boundary, replacing ``mark_wet`` when dry boundary particles are skipped) and
``neighbour_list_solid`` (the rows of the wet boundary and body particles, read by boundary_state,
fluid_rates of dynamic walls, the implicit wall mirror, the wall temperature and the body loads).
"""

from __future__ import annotations

from ...effects import Effect, _has_boundary, uses_neighbour_list

EFFECT = Effect("neighbour_list", "Verlet 1967 (Phys. Rev. 159:98), rebuilt every stage", ("x",), (),
                lambda sc: ("neighbour_list",) + (("neighbour_list_solid",) if _has_boundary(sc) else ()),
                active=uses_neighbour_list)
