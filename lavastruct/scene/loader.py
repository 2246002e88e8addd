"""Load a TOML scene, apply ``--set`` overrides, validate it against the schema.

All mistakes found are collected and raised together as one :class:`SceneError` whose
message names each key path and what was expected. Nothing is written before a scene
validates.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

from ..errors import SceneError
from . import schema as S

GEOMETRY_DIR = Path(__file__).resolve().parents[2] / "geometry"

_TYPE_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _check_scalar(tp, value, path, meta, errors):
    unit = f" ({meta.get('unit')})" if meta.get("unit") else ""
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            errors.append(f"{path}: expected {_TYPE_WORDS[tp]}{unit}, got {_describe(value)}")
            return None
        value = float(value)
        if not math.isfinite(value) and not meta.get("allow_inf"):
            # TOML has inf and nan literals; no key takes them (a NaN slips through every range check)
            errors.append(f"{path}: expected a finite number{unit}, got {value!r}")
            return None
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            errors.append(f"{path}: expected {_TYPE_WORDS[tp]}, got {_describe(value)}")
            return None
        if not -2**31 < value < 2**31:  # counts go to the device as int32
            errors.append(f"{path}: expected an integer of magnitude below 2^31, got {value!r}")
            return None
    elif tp is bool:
        if not isinstance(value, bool):
            errors.append(f"{path}: expected {_TYPE_WORDS[tp]}, got {_describe(value)}")
            return None
    elif tp is str:
        if not isinstance(value, str):
            errors.append(f"{path}: expected {_TYPE_WORDS[tp]}, got {_describe(value)}")
            return None
    choices = meta.get("choices")
    if choices and value not in choices:
        errors.append(f"{path}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
        return None
    if tp in (int, float):
        if meta.get("gt") is not None and not value > meta["gt"]:
            errors.append(f"{path}: expected a value > {meta['gt']}{unit}, got {value!r}")
        if meta.get("ge") is not None and not value >= meta["ge"]:
            errors.append(f"{path}: expected a value >= {meta['ge']}{unit}, got {value!r}")
        if meta.get("le") is not None and not value <= meta["le"]:
            errors.append(f"{path}: expected a value <= {meta['le']}{unit}, got {value!r}")
    return value


def _build(cls, data: Any, path: str, errors: list[str]):
    """Validate ``data`` (a dict from TOML) against dataclass ``cls``; return an instance or None."""
    if not isinstance(data, dict):
        errors.append(f"{path or 'scene'}: expected a table, got {_describe(data)}")
        return None
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    for key in data:
        if key not in fields:
            where = f"{path}.{key}" if path else key
            errors.append(f"{where}: unknown key (known keys here: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        where = f"{path}.{name}" if path else name
        tp = hints[name]
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                errors.append(f"{where}: missing required key ({f.metadata.get('doc', '')})")
            continue
        value = data[name]
        origin = typing.get_origin(tp)
        if dataclasses.is_dataclass(tp):
            built = _build(tp, value, where, errors)
            if built is not None:
                kwargs[name] = built
        elif origin is list:
            (item,) = typing.get_args(tp)
            if not isinstance(value, list):
                errors.append(f"{where}: expected a list, got {_describe(value)}")
                continue
            if dataclasses.is_dataclass(item):
                items = [_build(item, v, f"{where}[{k}]", errors) for k, v in enumerate(value)]
            else:
                length = f.metadata.get("length")
                # an empty list stands for "not given" only where the default itself is empty (box lo/hi of a mesh
                # region); gravity = [] is not "no gravity"
                optional_empty = (len(value) == 0 and f.default_factory is not dataclasses.MISSING
                                  and len(f.default_factory()) == 0)
                if length is not None and len(value) != length and not optional_empty:
                    errors.append(f"{where}: expected a list of {length} {_TYPE_WORDS[item].split(' ', 1)[1]}s, "
                                  f"got {len(value)} element(s)")
                    continue
                items = [_check_scalar(item, v, f"{where}[{k}]", f.metadata, errors) for k, v in enumerate(value)]
            if all(i is not None for i in items):
                kwargs[name] = items
        else:
            v = _check_scalar(tp, value, where, f.metadata, errors)
            if v is not None:
                kwargs[name] = v
    try:
        return cls(**kwargs)
    except TypeError:
        return None  # missing keys already reported


def parse_override(text: str) -> tuple[list[str], Any]:
    """``solver.dp=0.01`` -> (["solver", "dp"], 0.01). Values are TOML literals; bare words are strings."""
    if "=" not in text:
        raise SceneError(f"--set {text!r}: expected KEY=VALUE, e.g. solver.dp=0.01")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise SceneError(f"--set {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_overrides(raw: dict, overrides: list[str]) -> None:
    for text in overrides:
        keys, value = parse_override(text)
        node: Any = raw
        for k in keys[:-1]:
            if isinstance(node, list):
                try:
                    node = node[int(k)]
                except (ValueError, IndexError):
                    raise SceneError(f"--set {text!r}: {k!r} is not an index of that list (0..{len(node) - 1})")
            else:
                node = node.setdefault(k, {})
                if not isinstance(node, (dict, list)):
                    raise SceneError(f"--set {text!r}: {k!r} is not a table")
        if isinstance(node, list):
            try:
                node[int(keys[-1])] = value
            except (ValueError, IndexError):
                raise SceneError(f"--set {text!r}: {keys[-1]!r} is not an index of that list")
        else:
            node[keys[-1]] = value


def resolve_file(name: str, scene_dir: Path) -> Path | None:
    for base in (scene_dir, GEOMETRY_DIR, Path.cwd()):
        p = (base / name).resolve()
        if p.is_file():
            return p
    return None


def _semantic_checks(scene: S.Scene, scene_dir: Path, errors: list[str]) -> None:
    d, s = scene.domain, scene.solver
    for k in range(3):
        if not d.hi[k] > d.lo[k]:
            errors.append(f"domain.hi[{k}]: expected > domain.lo[{k}] = {d.lo[k]}, got {d.hi[k]}")
    for ax in d.periodic:
        if ax not in ("x", "y", "z"):
            errors.append(f"domain.periodic: expected axes among 'x', 'y', 'z', got {ax!r}")
            continue
        k = "xyz".index(ax)
        n = (d.hi[k] - d.lo[k]) / s.dp
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            errors.append(f"domain.periodic: axis {ax} length {d.hi[k] - d.lo[k]} m is not a multiple of "
                          f"solver.dp = {s.dp} m ({n:.4f} spacings)")
        elif round(n) * s.dp < 4 * s.h_factor * s.dp:
            errors.append(f"domain.periodic: axis {ax} must span at least twice the kernel support (4h = "
                          f"{4 * s.h_factor * s.dp:.4g} m), got {d.hi[k] - d.lo[k]} m")
    mv = scene.material.viscosity
    if mv.law == "constant" and (mv.nu > 0) == (mv.mu > 0):
        errors.append("material.viscosity: give exactly one of nu (m^2/s) or mu (Pa s), > 0")
    if mv.law == "arrhenius" and not (mv.mu_ref > 0 and mv.T_ref > 0):
        errors.append("material.viscosity: the arrhenius law needs mu_ref (Pa s) > 0 and T_ref (K) > 0")
    if mv.yield_law != "none" and mv.yield_stress_law == "constant" and not mv.yield_stress > 0:
        errors.append(f"material.viscosity.yield_stress: yield_law {mv.yield_law!r} needs a yield stress > 0 (Pa)")
    if mv.yield_stress_law == "dragoni1989":
        if mv.yield_law == "none":
            errors.append("material.viscosity.yield_stress_law: 'dragoni1989' needs yield_law 'bingham' or "
                          "'herschel_bulkley' (it is the yield stress of that law)")
        if not mv.dragoni_T_liquidus > 0:
            errors.append("material.viscosity.dragoni_T_liquidus: yield_stress_law 'dragoni1989' needs the liquidus "
                          "temperature > 0 (K)")
        from ..effects import lava_effects
        if "heat.temperature" not in lava_effects(scene):
            temps = sorted({r.temperature if r.temperature > 0 else scene.heat.T_fluid for r in scene.fluid})
            if len(temps) > 1:
                errors.append(f"material.viscosity.yield_stress_law: 'dragoni1989' in a scene without a temperature "
                              f"field is evaluated once at the fluid's temperature, but the fluid regions start at "
                              f"{temps} K; give them one temperature or simulate heat ([heat])")
    if s.linear.preconditioner == "two_level" and s.linear.operator != "assembled":
        errors.append('solver.linear.preconditioner: "two_level" builds its coarse operator from the assembled rows; '
                      'it needs solver.linear.operator = "assembled", got "matrix_free"')
    if s.boundary_layers * s.dp < 2 * s.h_factor * s.dp * 0.99:
        errors.append(f"solver.boundary_layers: {s.boundary_layers} layers ({s.boundary_layers * s.dp:.4g} m) do not "
                      f"cover the kernel support 2h = {2 * s.h_factor * s.dp:.4g} m; use at least "
                      f"{int(-(-2 * s.h_factor // 1))}")
    if not scene.fluid:
        errors.append("fluid: expected at least one [[fluid]] region")
    for k, f in enumerate(scene.fluid):
        _region_checks(f, f"fluid[{k}]", scene_dir, errors)
    for k, b in enumerate(scene.boundary):
        _region_checks(b, f"boundary[{k}]", scene_dir, errors)
        for face in b.open_faces:
            if face not in ("-x", "+x", "-y", "+y", "-z", "+z"):
                errors.append(f"boundary[{k}].open_faces: expected faces among -x,+x,-y,+y,-z,+z, got {face!r}")
        if b.type == "plane" and sum(c * c for c in b.normal) == 0:
            errors.append(f"boundary[{k}].normal: expected a non-zero vector")
    names = set()
    for k, b in enumerate(scene.body):
        _body_checks(b, f"body[{k}]", scene_dir, errors, names)
    if not errors:
        _body_placement_checks(scene, errors)
    _relation_checks(scene, errors)
    if scene.effects_disable:  # (the declarations are imported only to check a scene that names some)
        known = set(_effect_names())
        for e in scene.effects_disable:
            if e not in known:
                errors.append(f"effects_disable: unknown effect {e!r} (known: {', '.join(sorted(known))})")
    _probe_checks(scene, errors)


def _probe_checks(scene: S.Scene, errors: list[str]) -> None:
    """[[probe]] tables: unique names, known bodies, a finite position inside the domain box; a point probe
    (pressure, velocity) not inside a static solid or a body by more than dp/2 (on a surface is fine: its
    kernel-weighted fluid fraction is then ~0.5); a body probe within dp of its own body's surface.
    Signed distances (negative inside) from lavastruct/build/solids.py and build/bodies.py."""
    if not scene.probe:
        return

    import numpy as np

    from ..build.bodies import make_bodies
    from ..build.solids import solid_from_config

    d, s = scene.domain, scene.solver
    dp = s.dp

    def _vec(v):
        return "[" + ", ".join(f"{c:.6g}" for c in v) + "]"

    body_names = [b.name for b in scene.body]
    names: set = set()
    points, where_pt = [], []
    for k, pr in enumerate(scene.probe):
        where = f"probe[{k}]"
        if not pr.name or "/" in pr.name or pr.name in (".", ".."):
            errors.append(f"{where}.name: expected a non-empty name without '/', got {pr.name!r}")
        elif pr.name in names:
            errors.append(f"{where}.name: duplicate probe name {pr.name!r} (names must be unique)")
        names.add(pr.name)
        if pr.body and pr.body not in body_names:
            errors.append(f"{where}.body: unknown body {pr.body!r}, expected the name of a [[body]] "
                          f"(known: {', '.join(map(repr, body_names)) or 'none'})")
        outside = [a for i, a in enumerate("xyz") if not d.lo[i] <= pr.position[i] <= d.hi[i]]
        if outside:
            errors.append(f"{where}.position: expected a point inside the domain box {_vec(d.lo)} .. {_vec(d.hi)} "
                          f"(m), got {_vec(pr.position)} (outside along {', '.join(outside)})")
            continue
        points.append(pr.position)
        where_pt.append((k, pr))
    if not points:
        return
    pts = np.asarray(points, float)
    point_probe = np.array([pr.quantity in ("pressure", "velocity") for _, pr in where_pt])
    for j, b in enumerate(scene.boundary):
        try:
            sd = solid_from_config(b, f"boundary[{j}]", dp, s.boundary_layers).sdf(pts)
        except (SceneError, ValueError):
            continue  # a broken solid is reported by its own checks
        for i in np.nonzero(point_probe & (sd < -0.5 * dp))[0]:
            k, pr = where_pt[i]
            errors.append(f"probe[{k}].position: {_vec(pr.position)} is inside boundary[{j}] ({b.type}) by "
                          f"{-sd[i]:.4g} m; expected a point in the fluid region or on a solid surface (within "
                          f"dp/2 = {0.5 * dp:.4g} m)")
    if not scene.body:
        return
    try:
        bodies = make_bodies(scene)
    except (SceneError, ValueError):
        return
    for b in bodies:
        sd = b.sdf_world(pts)
        for i in range(len(pts)):
            k, pr = where_pt[i]
            if pr.body == b.name:
                if not (-0.5 * dp <= sd[i] <= dp if point_probe[i] else abs(sd[i]) <= dp):
                    errors.append(f"probe[{k}].position: {_vec(pr.position)} is {sd[i]:.4g} m from the surface of "
                                  f"its body {b.name!r} (negative inside); expected a point within dp = {dp:.4g} m "
                                  f"of that surface" + (" and at most dp/2 inside" if point_probe[i] else ""))
            elif point_probe[i] and sd[i] < -0.5 * dp:
                errors.append(f"probe[{k}].position: {_vec(pr.position)} is inside body {b.name!r} by "
                              f"{-sd[i]:.4g} m; expected a point in the fluid or on the body's surface (within dp/2 = "
                              f"{0.5 * dp:.4g} m), or set probe[{k}].body = {b.name!r} to move with it")


def _relation_checks(scene: S.Scene, errors: list[str]) -> None:
    """Relations between keys that each passed their own range check (issue 14)."""
    s, mv = scene.solver, scene.material.viscosity
    name = scene.name
    if (not name.strip() or name != name.strip() or any(c in name for c in '/\\\0:') or set(name) <= {"."}
            or any(ord(c) < 32 for c in name)):
        errors.append(f"name: expected a plain name (it names the default output directory runs/<name>: no '/', "
                      f"'\\', ':', control characters, leading or trailing blanks, not only dots), got {name!r}")
    if s.dt_min > s.dt_max:
        errors.append(f"solver.dt_min: expected a value <= solver.dt_max = {s.dt_max:g} s, got {s.dt_min:g} s")
    if mv.law == "vft":
        temps = sorted({r.temperature if r.temperature > 0 else scene.heat.T_fluid for r in scene.fluid})
        if temps and not temps[0] > mv.vft_C:
            errors.append(f"material.viscosity.vft_C: the VFT viscosity diverges at T = vft_C = {mv.vft_C:g} K; "
                          f"expected it below the fluid's initial temperature(s) {temps} K (heat.T_fluid or "
                          f"fluid[].temperature)")


def _body_placement_checks(scene: S.Scene, errors: list[str]) -> None:
    """Every body's initial bounding box overlaps the domain box, and no two bodies interpenetrate:
    their bounding boxes may touch (stacked tiles share a face) but not overlap by more than dp/2
    along every axis."""
    if not scene.body:
        return
    import numpy as np

    from ..build.bodies import make_bodies

    try:
        bodies = make_bodies(scene)
    except (SceneError, ValueError):
        return  # a broken body is reported when it is built
    d, tol = scene.domain, 0.5 * scene.solver.dp
    lo, hi = np.asarray(d.lo, float), np.asarray(d.hi, float)
    for b in bodies:
        blo, bhi = b.bounds
        if np.any(bhi < lo) or np.any(blo > hi):
            errors.append(f"body[{b.index}].position: body {b.name!r} spans {np.round(blo, 6).tolist()} .. "
                          f"{np.round(bhi, 6).tolist()} m, outside the domain box {list(d.lo)} .. {list(d.hi)} m; "
                          f"expected a body inside the domain")
    for i, a in enumerate(bodies):
        for b in bodies[i + 1:]:
            overlap = np.minimum(a.bounds[1], b.bounds[1]) - np.maximum(a.bounds[0], b.bounds[0])
            if np.all(overlap > tol):
                errors.append(f"body[{b.index}].position: body {b.name!r} overlaps body {a.name!r} (their bounding "
                              f"boxes overlap by {np.round(overlap, 6).tolist()} m, more than dp/2 = {tol:g} m along "
                              f"every axis); expected bodies that at most touch")


def _effect_names():
    """The effects a scene may name in effects_disable (the optional ones of the effect table)."""
    from ..effects import all_effects
    return [e.name for e in all_effects() if e.optional]


def _body_checks(b, where: str, scene_dir: Path, errors: list[str], names: set) -> None:
    if not b.name or "/" in b.name or b.name in (".", ".."):
        errors.append(f"{where}.name: expected a non-empty name without '/', got {b.name!r}")
    elif b.name in names:
        errors.append(f"{where}.name: duplicate body name {b.name!r}")
    names.add(b.name)
    if b.type == "box":
        if len(b.size) != 3 or any(not c > 0 for c in b.size):
            errors.append(f"{where}.size: type 'box' needs size, 3 numbers > 0 (m), got {b.size}")
    elif b.type == "mesh":
        _region_checks(b, where, scene_dir, errors)
    if (b.density > 0) == (b.mass > 0):
        errors.append(f"{where}: give exactly one of density (kg/m^3) or mass (kg), > 0")
    if sum(c * c for c in b.base_axis) == 0:
        errors.append(f"{where}.base_axis: expected a non-zero vector")


def _region_checks(r, where: str, scene_dir: Path, errors: list[str]) -> None:
    if r.type in ("box", "tank"):
        if len(r.lo) != 3 or len(r.hi) != 3:
            errors.append(f"{where}: type {r.type!r} needs lo and hi (3 numbers each, m)")
        elif any(not r.hi[k] > r.lo[k] for k in range(3)):
            errors.append(f"{where}.hi: expected every component > lo {r.lo}, got {r.hi}")
    if r.type == "mesh":
        if not r.file:
            errors.append(f"{where}.file: type 'mesh' needs a mesh file (STL/OBJ/PLY)")
        else:
            p = resolve_file(r.file, scene_dir)
            if p is None:
                errors.append(f"{where}.file: mesh file {r.file!r} not found (looked in {scene_dir}, {GEOMETRY_DIR}, "
                              f"and the working directory)")
            elif p.suffix.lower() not in (".stl", ".obj", ".ply", ".off", ".glb"):
                errors.append(f"{where}.file: expected an STL/OBJ/PLY mesh, got {p.name!r}")
            else:
                r.file = str(p)


def load_scene(path: str | Path, overrides: list[str] | None = None) -> S.Scene:
    """Read, override, validate. Raises :class:`SceneError` listing every problem found."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: scene file not found")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}")
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text (TOML) file")
    return scene_from_dict(raw, overrides or [], source=str(path), scene_dir=path.resolve().parent)


def scene_from_dict(raw: dict, overrides: list[str] | None = None, source: str = "<dict>",
                    scene_dir: Path | None = None) -> S.Scene:
    apply_overrides(raw, overrides or [])
    errors: list[str] = []
    scene = _build(S.Scene, raw, "", errors)
    if scene is not None and not errors:
        _semantic_checks(scene, scene_dir or Path.cwd(), errors)
    if errors:
        raise SceneError(f"{source}: invalid scene:\n  " + "\n  ".join(errors))
    scene.source = source
    return scene


def scene_to_dict(scene) -> dict:
    """The resolved scene (defaults filled in) as plain data, for saving beside the output."""
    out = dataclasses.asdict(scene)
    out.pop("source", None)
    return out


def schema_rows(cls=S.Scene, prefix: str = ""):
    """(key, type, unit, default, doc) for every key, for the docs."""
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        tp = hints[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            yield from schema_rows(tp, key + ".")
            continue
        args = typing.get_args(tp)
        if typing.get_origin(tp) is list and args and dataclasses.is_dataclass(args[0]):
            yield (f"[[{key}]]", "table list", "", "required" if f.default_factory is dataclasses.MISSING else "[]",
                   f.metadata.get("doc", ""))
            yield from schema_rows(args[0], key + "[].")
            continue
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = repr(f.default_factory())
        else:
            default = "required"
        tname = getattr(tp, "__name__", str(tp)).replace("typing.", "")
        if typing.get_origin(tp) is list:
            tname = f"list[{args[0].__name__}]"
        doc = f.metadata.get("doc", "")
        if f.metadata.get("choices"):
            doc += " (one of: " + ", ".join(map(str, f.metadata["choices"])) + ")"
        yield (key, tname, f.metadata.get("unit", ""), default, doc)
