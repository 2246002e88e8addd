"""The layout of a run's files: the one place for every group, dataset and attribute name.

Used by the writer (``io/hdf5.py``: :class:`RunWriter`, :func:`write_checkpoint`) and by the readers
(``report/read.py``, ``report/probes.py``); README "Output layout" describes the same file for users.
No h5py or Warp import here.

Every name is an :class:`Item`: a ``str`` (usable directly as an h5py key, ``g[Bodies.FORCE]``) that
also carries its unit, its shape, its dtype as stored, and a line of documentation. Shapes are
symbolic: ``K`` one row per host sync (the same rows in /diagnostics, /bodies and /bodies_wall),
``N`` fluid particles, ``Nb`` boundary particles (static walls, then the body particles), ``Ntot =
N + Nb``, ``Nbb`` body particles (all bodies, scene order), ``n`` the particles of one body,
``Nbody`` bodies, ``Kp`` the samples of one probe; ``()`` a scalar attribute. Dtypes are numpy's
codes (``f8``, ``f4``, ``i4``, ``i1``, ``i8`` for Python ints stored as attributes), ``str`` for text
and ``json`` for text holding JSON. Units are SI; ``-`` dimensionless, ``""`` a count, index, flag or text.

``result.h5`` (:data:`RESULT_FILE`; format :data:`FORMAT`, version :data:`FORMAT_VERSION`)::

  /                       attrs Root.ATTRS
  /boundary/x             Boundary.X
  /frames/NNNNNN          attrs Frames.ATTRS; datasets Frames.ARRAYS + the active effects' fields
  /diagnostics/<name>     Diagnostics.ROWS (K,) f8, one row per host sync
  /bodies                 attrs Bodies.ATTRS              (scenes with [[body]])
  /bodies/<name>          attrs Bodies.BODY_ATTRS; datasets Bodies.PARTICLES (static), Bodies.SERIES (K rows)
  /bodies_wall            attrs BodiesWall.ATTRS; datasets BodiesWall.SERIES (K rows; some body of kind "tile")
  /probes                 attrs Probes.ATTRS              (scenes with [[probe]])
  /probes/<name>          attrs Probes.PROBE_ATTRS; datasets probe_series(quantity) (Kp rows)

Frames are flushed as they are written, so the file stays readable if the run dies. ``checkpoint.h5``
(:data:`CHECKPOINT_FILE`, format :data:`Checkpoint.FORMAT`) is described by :class:`Checkpoint`.
"""

from __future__ import annotations


class Item(str):
    """A name in a run file (the ``str`` itself) with its unit, shape, dtype and documentation.

    ``since``: the format version that introduced it (readers of older files fall back)."""

    unit: str
    shape: tuple
    dtype: str
    doc: str
    since: int

    def __new__(cls, name: str, unit: str, shape: tuple, dtype: str, doc: str, since: int = 1):
        s = super().__new__(cls, name)
        s.unit, s.shape, s.dtype, s.doc, s.since = unit, tuple(shape), dtype, doc, since
        return s

    def __reduce__(self):                  # copy and pickle: str's own would call __new__ with the name only
        return Item, (str(self), self.unit, self.shape, self.dtype, self.doc, self.since)

    @property
    def tail(self) -> tuple:
        """The fixed trailing dimensions of a series (its shape after the row axis), e.g. (3,)."""
        return tuple(d for d in self.shape[1:] if isinstance(d, int))

    def describe(self) -> str:
        shape = "(" + ",".join(str(d) for d in self.shape) + ("," if len(self.shape) == 1 else "") + ")"
        return f"{str(self)} {shape} {self.dtype} [{self.unit}] {self.doc}"


def _names(*items: Item) -> tuple:
    return tuple(items)


# ---- files of a run directory ---------------------------------------------------------------------------
RESULT_FILE = "result.h5"
XDMF_FILE = "result.xdmf"                  # ParaView sidecar of the frames (written by RunWriter)
RESOLVED_SCENE_FILE = "scene.resolved.json"
CHECKPOINT_FILE = "checkpoint.h5"
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"     # the first 8 bytes of every HDF5 file

FORMAT = "lavastruct-run"
#: 2: /bodies/<name> gained the interval records (force_mean, torque_*_mean, interval, force_peak,
#: t_peak), /bodies_wall, and status became a bit mask (lavastruct/motion.py); version-1 files stay
#: readable by the report (last-step rows, status enum)
FORMAT_VERSION = 2


class Root:
    """Attributes of ``/``."""

    FORMAT = Item("format", "", (), "str", f'always "{FORMAT}"')
    FORMAT_VERSION = Item("format_version", "", (), "i8", f"layout version ({FORMAT_VERSION}; 1 if absent)")
    LAVASTRUCT_VERSION = Item("lavastruct_version", "", (), "str", "version of the code that wrote the file")
    RUN_ID = Item("run_id", "", (), "str", "random hex id; a checkpoint resumes only the run of its id")
    STATUS = Item("status", "", (), "str", 'one of STATUSES ("running" while written; "unknown" if absent)')
    ERROR = Item("error", "", (), "str", "message of a run that did not end ok")
    RESUMED = Item("resumed", "", (), "i8", "how many times the run was resumed from a checkpoint")
    SCENE = Item("scene", "", (), "json", "the resolved scene")
    SCENE_SOURCE = Item("scene_source", "", (), "str", "path of the scene file")
    DEVICE = Item("device", "", (), "str", 'Warp device ("cpu", "cuda:0")')
    DP = Item("dp", "m", (), "f8", "particle spacing")
    H = Item("h", "m", (), "f8", "smoothing length")
    C0 = Item("c0", "m/s", (), "f8", "numerical speed of sound")
    RHO0 = Item("rho0", "kg/m^3", (), "f8", "reference density")
    N_FLUID = Item("n_fluid", "", (), "i8", "N, fluid particles")
    N_BOUNDARY = Item("n_boundary", "", (), "i8", "Nb, boundary particles (walls and bodies)")
    EFFECTS = Item("effects", "", (), "json", "list of the active effects' names")
    SCHEME = Item("scheme", "", (), "str", 'time integration scheme ("explicit", "semi_implicit", "auto")')
    WALL_S = Item("wall_s", "s", (), "f8", "wall-clock time of the run (set at its end)")
    STEPS = Item("steps", "", (), "i8", "fluid steps taken (set at its end)")
    T = Item("t", "s", (), "f8", "simulated time reached (set at its end)")
    ATTRS = _names(FORMAT, FORMAT_VERSION, LAVASTRUCT_VERSION, RUN_ID, STATUS, ERROR, RESUMED, SCENE,
                   SCENE_SOURCE, DEVICE, DP, H, C0, RHO0, N_FLUID, N_BOUNDARY, EFFECTS, SCHEME, WALL_S, STEPS, T)
    #: values of STATUS: "running" (still running, or killed), "ok", "interrupted" (a signal), "blow-up", "error"
    STATUSES = ("running", "ok", "interrupted", "blow-up", "error")
    STATUS_RUNNING, STATUS_OK, STATUS_INTERRUPTED, STATUS_BLOW_UP, STATUS_ERROR = STATUSES
    STATUS_UNKNOWN = "unknown"             # what a reader reports when the attribute is absent


class Boundary:
    """``/boundary``: the static boundary particles."""

    GROUP = "boundary"
    X = Item("x", "m", ("Nb", 3), "f4", "boundary particle positions at t = 0 (static walls, then bodies)")


class Frames:
    """``/frames/NNNNNN`` (:func:`frame_key`): one group per output time, fluid particles only (N rows), in
    build order in every frame (row i is the same particle throughout, however solver.resort_every moved it in
    memory: solve/reorder.py).

    Every field of the State (model.State: x, v, rho, p, active, T) and of the step's Workspace (mu and
    the effects' work fields) is stored under its own name except :data:`NOT_STORED` (the rates); the
    active effects add theirs (e.g. temperature ``T`` (N,) f4 [K]), README "Output layout"."""

    GROUP = "frames"
    T = Item("t", "s", (), "f8", "time of the frame")
    STEP = Item("step", "", (), "i8", "fluid steps taken")
    DT = Item("dt", "s", (), "f8", "the last step's dt")
    ATTRS = _names(T, STEP, DT)
    X = Item("x", "m", ("N", 3), "f4", "fluid particle positions")
    V = Item("v", "m/s", ("N", 3), "f4", "velocities")
    RHO = Item("rho", "kg/m^3", ("N",), "f4", "densities")
    P = Item("p", "Pa", ("N",), "f4", "pressures")
    MU = Item("mu", "Pa s", ("N",), "f4", "dynamic viscosities")
    ACTIVE = Item("active", "", ("N",), "i1", "1 for a particle in the domain, 0 once it left (lost)")
    BOUNDARY_P = Item("boundary_p", "Pa", ("Nb",), "f4", "boundary particle pressures (only with output.boundary)")
    BODY_P = Item("body_p", "Pa", ("Nbb",), "f4", "pressure of every body particle (bodies in scene order)")
    BODY_FORCE = Item("body_force", "N", ("Nbb", 3), "f4", "fluid force on every body particle, world frame")
    BODY_POSE = Item("body_pose", "m | -", ("Nbody", 7), "f4", "COM position and quaternion xyzw of every body")
    ARRAYS = _names(X, V, RHO, P, MU, ACTIVE, BOUNDARY_P, BODY_P, BODY_FORCE, BODY_POSE)
    #: candidate names of the temperature field of the heat effects (K), first present wins
    TEMPERATURE = (Item("T", "K", ("N",), "f4", "temperature (heat effects)"),
                   Item("temperature", "K", ("N",), "f4", "temperature (older name)"))
    #: Workspace fields that are never written to a frame (rates of the step)
    NOT_STORED = ("a", "drho")
    #: datasets that are not per-fluid-particle fields (positions, the flag, the boundary and body arrays)
    NOT_FIELDS = (X, ACTIVE, BOUNDARY_P, BODY_P, BODY_FORCE, BODY_POSE)


def frame_key(k: int) -> str:
    """The name of the k-th frame's group in /frames (six digits, so that names sort in time order)."""
    return f"{k:06d}"


class Diagnostics:
    """``/diagnostics/<name>``: (K,) f8, one row per host sync; the names are the keys of the run's
    diagnostics rows (``Simulation.diagnostics``); documented here, written as they come."""

    GROUP = "diagnostics"
    T = Item("t", "s", ("K",), "f8", "time")
    STEP = Item("step", "", ("K",), "f8", "fluid steps taken")
    DT = Item("dt", "s", ("K",), "f8", "the last step's dt (the held dt when solver.dt_hold is on)")
    DT_LIMIT = Item("dt_limit", "s", ("K",), "f8", "the last step's own dt limit (sph/fluid.py compute_dt)")
    DT_ACCELERATION = Item("dt_acceleration", "s", ("K",), "f8", "dt limit of the acceleration criterion")
    DT_SOUND = Item("dt_sound", "s", ("K",), "f8", "dt limit of the sound speed (CFL)")
    DT_VISCOUS = Item("dt_viscous", "s", ("K",), "f8", "dt limit of the viscous criterion")
    KINETIC_ENERGY = Item("kinetic_energy", "J", ("K",), "f8", "kinetic energy of the fluid")
    VMAX = Item("vmax", "m/s", ("K",), "f8", "largest fluid speed since the previous row")
    LOST = Item("lost", "", ("K",), "f8", "particles that left the domain")
    SCHEME = Item("scheme", "", ("K",), "f8", "0 explicit, 1 semi-implicit")
    DT_HELD = Item("dt_held", "s", ("K",), "f8", "the dt held over the chunk (solver.dt_hold on; 0: adaptive)")
    DT_HELD_OVER_LIMIT = Item("dt_held_over_limit", "", ("K",), "f8",
                              "steps since t = 0 whose held dt exceeded their own limit")
    CG_SOLVES = Item("cg_solves", "", ("K",), "f8", "implicit viscous solves (semi-implicit)")
    CG_ITERATIONS = Item("cg_iterations", "", ("K",), "f8", "their Krylov (CG / BiCGSTAB) iterations")
    CG_NOT_CONVERGED = Item("cg_not_converged", "", ("K",), "f8", "solves that did not converge")
    CG_LAST_RESIDUAL = Item("cg_last_residual", "-", ("K",), "f8", "relative residual of the last solve")
    SOLVE_ITERATIONS = Item("solve_iterations", "", ("S",), "f8", "iterations of every solve, one row per solve")
    SOLVE_RESIDUAL = Item("solve_residual", "-", ("S",), "f8", "relative residual of every solve")
    ROWS = _names(T, STEP, DT, DT_LIMIT, DT_ACCELERATION, DT_SOUND, DT_VISCOUS, KINETIC_ENERGY, VMAX, LOST, SCHEME,
                  DT_HELD, DT_HELD_OVER_LIMIT, CG_SOLVES, CG_ITERATIONS, CG_NOT_CONVERGED, CG_LAST_RESIDUAL,
                  SOLVE_ITERATIONS, SOLVE_RESIDUAL)
    DTYPE = "f8"


class Bodies:
    """``/bodies`` and ``/bodies/<name>`` (scenes with [[body]] tables; effect coupling.newton)."""

    GROUP = "bodies"
    NAMES = Item("names", "", (), "json", "list of the body names, scene order")
    N_BODY_PARTICLES = Item("n_body_particles", "", (), "i8", "Nbb")
    SUBSTEPS = Item("substeps", "", (), "i8", "rigid-body substeps per fluid step")
    RELAXATION = Item("relaxation", "-", (), "f8", "relaxation factor of the applied fluid wrench")
    ATTRS = _names(NAMES, N_BODY_PARTICLES, SUBSTEPS, RELAXATION)

    KIND = Item("kind", "", (), "str", '"tile" or "floating" (mode "free")')
    MODE = Item("mode", "", (), "str", '"fixed", "resting", "jointed" or "free"')
    MASS = Item("mass", "kg", (), "f8", "mass")
    COM0 = Item("com0", "m", (3,), "f8", "world COM at t = 0")
    HALF_EXTENTS = Item("half_extents", "m", (3,), "f8", "half size of the box (a mesh: of its body-frame bounds)")
    BOUNDS = Item("bounds", "m", (2, 3), "f8", "world AABB at t = 0 (lo, hi)")
    BASE_POINT = Item("base_point", "m", (3,), "f8", "a point of the line the overturning moment is taken about")
    BASE_AXIS = Item("base_axis", "-", (3,), "f8", "unit direction of that line")
    FIRST_PARTICLE = Item("first_particle", "", (), "i8", "row of the body's first particle in body_p")
    N_PARTICLES = Item("n_particles", "", (), "i8", "n, the body's particles")
    BREAK_FORCE = Item("break_force", "N", (), "f8", "|fluid force| that releases a jointed body's joint")
    BODY_ATTRS = _names(KIND, MODE, MASS, COM0, HALF_EXTENTS, BOUNDS, BASE_POINT, BASE_AXIS, FIRST_PARTICLE,
                        N_PARTICLES, BREAK_FORCE)
    KIND_TILE = "tile"                     # the value of KIND for a wall tile

    PARTICLE_INDEX = Item("particle_index", "", ("n",), "i4", "rows of the body's particles in body_p, body_force")
    X_LOCAL = Item("x_local", "m", ("n", 3), "f4", "particle positions in the body frame (origin at the COM)")
    NORMAL_LOCAL = Item("normal_local", "-", ("n", 3), "f4", "outward unit surface normal in the body frame")
    DEPTH = Item("depth", "m", ("n",), "f4", "depth of the particle below the body surface (first layer: dp/2)")
    PARTICLES = _names(PARTICLE_INDEX, X_LOCAL, NORMAL_LOCAL, DEPTH)

    T = Item("t", "s", ("K",), "f8", "time of the row (host sync)")
    FORCE = Item("force", "N", ("K", 3), "f8", "fluid force, world frame, of the LAST STEP before the row")
    TORQUE_COM = Item("torque_com", "N m", ("K", 3), "f8", "fluid torque about the current COM (last step)")
    TORQUE_BASE = Item("torque_base", "N m", ("K", 3), "f8", "fluid torque about base_point (last step)")
    P_MAX = Item("p_max", "Pa", ("K",), "f8", "largest pressure on the body's particles since the previous row")
    IMPULSE = Item("impulse", "N s", ("K", 3), "f8", "sum over every step of force dt since t = 0")
    POSE = Item("pose", "m | -", ("K", 7), "f8", "COM position and orientation quaternion xyzw, world frame")
    VELOCITY = Item("velocity", "m/s | rad/s", ("K", 6), "f8", "COM linear and angular velocity, world frame")
    STATUS = Item("status", "", ("K",), "i4", "sticky motion bit mask (lavastruct/motion.py); version 1: an enum "
                                                "0 in place, 1 slid, 2 toppled, 3 released (sticky maximum)")
    FORCE_MEAN = Item("force_mean", "N", ("K", 3), "f8", "interval mean (sum F dt) / (sum dt) since the previous "
                                                         "row; row 0 zeros", since=2)
    TORQUE_COM_MEAN = Item("torque_com_mean", "N m", ("K", 3), "f8", "the same for torque_com", since=2)
    TORQUE_BASE_MEAN = Item("torque_base_mean", "N m", ("K", 3), "f8", "the same for torque_base", since=2)
    INTERVAL = Item("interval", "s", ("K",), "f8", "sum of dt of the interval ending at the row; row 0: 0", since=2)
    FORCE_PEAK = Item("force_peak", "N", ("K", 3), "f8", "force of the step of largest |F| in the interval",
                      since=2)
    T_PEAK = Item("t_peak", "s", ("K",), "f8", "its time t^n + dt/2 (row 0: 0)", since=2)
    #: every series, in the order they are created; their rows come from NewtonCoupling.sync_rows
    SERIES = _names(T, FORCE, TORQUE_COM, TORQUE_BASE, P_MAX, IMPULSE, POSE, VELOCITY, STATUS,
                    FORCE_MEAN, TORQUE_COM_MEAN, TORQUE_BASE_MEAN, INTERVAL, FORCE_PEAK, T_PEAK)
    #: the interval records of format version 2
    INTERVAL_RECORDS = tuple(s for s in SERIES if s.since == 2)


class BodiesWall:
    """``/bodies_wall`` (format 2; scenes with some body of kind "tile"): the every-step peak of the
    summed force of the tiles, one row per host sync (the rows of /bodies)."""

    GROUP = "bodies_wall"
    TILES = Item("tiles", "", (), "json", "list of the tile names")
    ATTRS = _names(TILES)
    T = Item("t", "s", ("K",), "f8", "time of the row")
    FORCE_PEAK = Item("force_peak", "N", ("K", 3), "f8", "the step of largest |sum of the tiles' fluid forces| "
                                                         "in the interval")
    T_PEAK = Item("t_peak", "s", ("K",), "f8", "its time t^n + dt/2 (row 0: 0)")
    SERIES = _names(T, FORCE_PEAK, T_PEAK)
    #: the keys of these series in the rows of NewtonCoupling.sync_rows (beside the /bodies series)
    ROW_KEYS = {T: Bodies.T, FORCE_PEAK: "wall_force_peak", T_PEAK: "wall_t_peak"}


class Probes:
    """``/probes`` and ``/probes/<name>`` (scenes with [[probe]] tables; lavastruct/sph/probes.py)."""

    GROUP = "probes"
    NAMES = Item("names", "", (), "json", "list of the probe names, scene order")
    ATTRS = _names(NAMES)
    QUANTITY = Item("quantity", "", (), "str", '"pressure", "velocity" or "height"')
    UNIT = Item("unit", "", (), "str", 'unit of value: "Pa", "m/s" or "m"')
    POSITION = Item("position", "m", (3,), "f8", "world position at t = 0 (height: the gauge foot z0)")
    BODY = Item("body", "", (), "str", 'the body the probe moves with ("" if fixed)')
    INTERVAL = Item("interval", "s", (), "f8", "sampling interval (0: every step)")
    PROBE_ATTRS = _names(QUANTITY, UNIT, POSITION, BODY, INTERVAL)
    T = Item("t", "s", ("Kp",), "f8", "sample times: t^n of every step, or of the first step at or after each "
                                      "multiple of interval")
    VALUE = Item("value", "Pa | m | m/s", ("Kp",), "f4", "pressure [Pa] or height above z0 [m]; velocity: "
                                                         "(Kp,3) [m/s]")
    COVERAGE = Item("coverage", "-", ("Kp",), "f4", "kernel-weighted fluid fraction (height: at the gauge foot)")
    ELEVATION = Item("elevation", "m", ("Kp",), "f4", "height probes only: free-surface elevation (z0 + value)")
    VECTOR_QUANTITY = "velocity"           # the quantity whose value is (Kp,3)
    HEIGHT_QUANTITY = "height"             # the quantity that also stores ELEVATION


def probe_series(quantity: str) -> tuple:
    """(Item, trailing shape) of each series of a probe of this quantity, in the order they are created."""
    out = [(Probes.T, ()), (Probes.VALUE, (3,) if quantity == Probes.VECTOR_QUANTITY else ()), (Probes.COVERAGE, ())]
    if quantity == Probes.HEIGHT_QUANTITY:
        out.append((Probes.ELEVATION, ()))
    return tuple(out)


class Checkpoint:
    """``checkpoint.h5``: the full state of a run at one step, written atomically (write_checkpoint).

    Root datasets: STATE (every particle, fluid then boundary: Ntot rows, the device arrays as they
    are, in the run's memory order: /more/particle_ids holds the build index of each row, solve/reorder.py)
    and the effects' fields (the State's and the Workspace's extra) under their names; /more: the
    rest of what a step depends on (Recorder.checkpoint), /bodies: the rigid-body state
    (NewtonCoupling.checkpoint_arrays)."""

    FORMAT = "lavastruct-checkpoint"
    A_FORMAT = Root.FORMAT
    T = Item("t", "s", (), "f8", "time of the state")
    STEP = Item("step", "", (), "i8", "fluid steps taken")
    DT = Item("dt", "s", (), "f8", "the next step's dt")
    RUN = Item("run", "", (), "json", "host counters of the run loop and the row counts of result.h5")
    SCENE = Item("scene", "", (), "json", "the resolved scene")
    ATTRS = _names(A_FORMAT, T, STEP, DT, RUN, SCENE)
    #: the arrays at the root, under the name of the State field they hold (mu: the Workspace's)
    STATE = (Item(Frames.X, "m", ("Ntot", 3), "f4", "positions"),
             Item(Frames.V, "m/s", ("Ntot", 3), "f4", "velocities"),
             Item(Frames.RHO, "kg/m^3", ("Ntot",), "f4", "densities"),
             Item(Frames.P, "Pa", ("Ntot",), "f4", "pressures"),
             Item(Frames.MU, "Pa s", ("Ntot",), "f4", "dynamic viscosities"),
             Item(Frames.ACTIVE, "", ("Ntot",), "i4", "1 in the domain, 0 lost"))
    MORE = "more"
    BODIES = Bodies.GROUP
