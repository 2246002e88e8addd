"""Issue 12's targets read off the JSON a GPU session wrote (``bash benchmarks/gpu_session.sh``): each target
met, missed (by how much) or without data, and a markdown table of every timing file, for benchmarks/RESULTS.md.

    python benchmarks/targets.py FILES_AT/results.tar   # what gpu_session.sh packed (folders and JSON files too)
    python benchmarks/targets.py DIR [DIR ...] --out targets.json

Targets (issue 12; one H100 or H200, float32, default tolerance):

- crucible at the cap (``--set fluid.0.temperature=1100``), dp 0.008: 1 s simulated in at most 30 s of wall time;
- explicit throughput at about 1M particles: at least 150 MIPPS (million particle-steps per second);
- explicit ms/step from about 100k to 1M particles (the crucible at dp 0.008, 0.004, 0.0028) within 15% of
  linear: ms/step per particle at most 1.15 times that of the smallest;
- about 2.8M particles (semi-implicit crucible at the cap, dp 0.00195), 1 s simulated in at most 2,000 s;
- coupled wall_impact at dp 0.005: the coupling at most 20% of the step (1 - fixed / free ms/step);
- doubling the empty length of a tank changes ms/step by less than 10%.

The amortised cost of the two-level preconditioner's refreshes (``coarse_refresh_s_mean / coarse_every`` per
step) is added to its ms/step where the JSON carries them. Reads only; no device needed.
"""

from __future__ import annotations

import argparse
import json
import tarfile
from pathlib import Path


def _load(dirs) -> dict[str, dict]:
    docs = {}
    for d in dirs:  # a tar of JSON files (gpu_session.sh results.tar), a directory's JSON files, or a JSON file
        if str(d).endswith(".tar"):
            with tarfile.open(d) as tar:
                for m in sorted(tar.getmembers(), key=lambda m: m.name):
                    if m.isfile() and m.name.endswith(".json"):
                        try:
                            docs[Path(m.name).name] = json.loads(tar.extractfile(m).read())
                        except ValueError as e:
                            print(f"skipped {d}:{m.name}: {e}")
            continue
        for p in [Path(d)] if Path(d).is_file() else sorted(Path(d).glob("*.json")):
            try:
                docs[p.name] = json.loads(p.read_text())
            except (OSError, ValueError) as e:
                print(f"skipped {p}: {e}")
    return docs


def _gpu(doc) -> bool:
    return str(doc.get("device", "")).startswith("cuda")


def _rows(doc) -> list[dict]:
    return [r for r in doc.get("results", []) if isinstance(r, dict) and "ms_per_step" in r]


def _amortised_ms(r: dict) -> float:
    """ms/step with the two-level refreshes' host time spread over the steps between them."""
    ms = float(r["ms_per_step"])
    if r.get("coarse_every") and r.get("coarse_refresh_s_mean") is not None:
        ms += 1e3 * float(r["coarse_refresh_s_mean"]) / float(r["coarse_every"])
    return ms


def _verdict(name, value, limit, unit, better="lower", note=""):
    if value is None:
        return dict(target=name, status="no data", limit=limit, unit=unit, note=note)
    ok = value <= limit if better == "lower" else value >= limit
    factor = value / limit if better == "lower" else limit / value
    return dict(target=name, status="met" if ok else "missed", value=value, limit=limit, unit=unit,
                factor_over_limit=None if ok else factor, note=note)


def _wall_per_sim(r: dict):
    """Wall s per simulated s with the refreshes amortised (ms/step / mean dt)."""
    dt = r.get("mean_dt_s")
    if not dt:
        return r.get("wall_s_per_sim_s")
    return 1e-3 * _amortised_ms(r) / float(dt)


def check(docs: dict[str, dict]) -> list[dict]:
    """The targets' verdicts from the GPU files among ``docs`` (CPU files are left out)."""
    docs = {k: v for k, v in docs.items() if _gpu(v)}
    out = []
    # 1. the 30 s target: the fastest semi-implicit variant of the cap files
    cands = []
    for name, doc in docs.items():
        if ("crucible_cap" in name or "crucible_incline_cap" in name) and "dp0.008" in name:
            cands += [(name, r) for r in _rows(doc) if r.get("scheme") == "semi_implicit"]
    best = min(cands, key=lambda c: _wall_per_sim(c[1]) or float("inf"), default=None)
    out.append(_verdict("crucible at the cap, dp 0.008: wall s per simulated s", None if best is None else
                        _wall_per_sim(best[1]), 30.0, "s/s",
                        note="" if best is None else f"{best[0]} variant {best[1].get('variant')}: "
                        f"{_amortised_ms(best[1]):.2f} ms/step, {best[1].get('cg_iterations_per_step', '-')} it/step"))
    # 2./3. explicit throughput and scaling (scale part)
    scale = []
    for name, doc in docs.items():
        if name.startswith("run_crucible_scale_dp"):
            rows = [r for r in _rows(doc) if r.get("scheme") == "explicit"]
            if rows:
                scale.append(max(rows, key=lambda r: r.get("mipps", 0.0)))
    scale.sort(key=lambda r: r["particles"])
    big = [r for r in scale if r["particles"] >= 0.9e6]
    out.append(_verdict("explicit MIPPS at about 1M particles", max((r["mipps"] for r in big), default=None),
                        150.0, "MIPPS", better="higher",
                        note=", ".join(f"{r['particles']:,}: {r['mipps']:.1f} ({r['variant']})" for r in scale)))
    # the target's range starts at about 100k (dp 0.008): without that file there is no verdict (the 2026-12-21
    # call lost it, and 484k -> 1.13M alone had read as the target)
    lin = None
    if len(scale) >= 2 and scale[0]["particles"] <= 2e5:
        per = [r["ms_per_step"] / r["particles"] for r in scale]
        lin = max(p / per[0] for p in per[1:])
    out.append(_verdict("explicit ms/step per particle against the smallest (within 15% of linear)", lin, 1.15, "x",
                        note=", ".join(f"{r['particles']:,}: {r['ms_per_step']:.2f} ms" for r in scale)
                        + ("" if lin is not None or not scale else " (no run near 100k particles)")))
    # 4. about 2.8M particles semi-implicit
    si = [(n, r) for n, d in docs.items() if n.startswith("run_crucible_scale_si_dp") for r in _rows(d)]
    si = [c for c in si if c[1]["particles"] >= 2.4e6]
    best = min(si, key=lambda c: _wall_per_sim(c[1]) or float("inf"), default=None)
    out.append(_verdict("about 2.8M particles, semi-implicit: wall s per simulated s",
                        None if best is None else _wall_per_sim(best[1]), 2000.0, "s/s",
                        note="" if best is None else f"{best[1]['particles']:,} particles, "
                        f"{best[1]['ms_per_step']:.1f} ms/step, dt {best[1].get('mean_dt_s', 0):.3g} s"))
    # 5. coupling share
    share = note = None
    doc = next((d for n, d in sorted(docs.items()) if n.startswith("run_wall_impact_coupled")), None)
    if doc:
        by = {r["variant"]: r for r in _rows(doc)}
        if "free" in by and "fixed" in by:
            share = 1.0 - by["fixed"]["ms_per_step"] / by["free"]["ms_per_step"]
            note = f"free {by['free']['ms_per_step']:.2f} ms, fixed {by['fixed']['ms_per_step']:.2f} ms"
    out.append(_verdict("coupling's share of the wall_impact step (dp 0.005)", share, 0.20, "", note=note or ""))
    # 6. tank doubling
    dbl = None
    doc = next((d for n, d in sorted(docs.items()) if n.startswith("boundary_cost_gpu")), None)
    if doc:
        runs = {r["length_factor"]: r for r in doc.get("runs", []) if r.get("skip_dry_boundary")}
        if 1 in runs and 2 in runs:
            dbl = runs[2]["ms_per_step"] / runs[1]["ms_per_step"] - 1.0
    out.append(_verdict("tank made twice as long: ms/step change", dbl, 0.10, ""))
    return out


def table(docs: dict[str, dict]) -> str:
    """Markdown, one row per timed variant of every file with results rows."""
    lines = ["| file | variant | card | particles (fluid) | ms/step | it/step | MIPPS | wall s / sim s | "
             "aggregates | refresh s (invert s) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, doc in sorted(docs.items()):
        for r in _rows(doc):
            it = r.get("cg_iterations_per_step")
            agg = r.get("coarse_size")
            ref = r.get("coarse_refresh_s_mean")
            inv = r.get("coarse_invert_s_mean")
            lines.append(
                f"| {name} | {r.get('variant', r.get('scheme'))} | {doc.get('card', '-')} | "
                f"{r.get('particles', 0):,} ({r.get('fluid_particles', 0):,}) | {r['ms_per_step']:.2f} | "
                f"{'-' if it is None else f'{it:.1f}'} | {r.get('mipps', float('nan')):.1f} | "
                f"{r.get('wall_s_per_sim_s', float('nan')):.1f} | {'-' if agg is None else agg} | "
                f"{'-' if ref is None else f'{ref:.3f}'}{'' if inv is None else f' ({inv:.3f})'} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="a GPU session's results.tar, folders or JSON files")
    ap.add_argument("--out", default=None, help="write the verdicts as JSON here")
    a = ap.parse_args(argv)
    docs = _load(a.dirs)
    print(table(docs))
    print()
    verdicts = check(docs)
    for v in verdicts:
        val = "" if v["status"] == "no data" else f" {v['value']:.4g} {v['unit']} (limit {v['limit']:g})"
        over = f", x{v['factor_over_limit']:.2f} over" if v.get("factor_over_limit") else ""
        print(f"{v['status']:>8}: {v['target']}{val}{over}{'; ' + v['note'] if v.get('note') else ''}")
    if a.out:
        Path(a.out).write_text(json.dumps(dict(files=sorted(docs), targets=verdicts), indent=2) + "\n")
    return verdicts


if __name__ == "__main__":
    main()
