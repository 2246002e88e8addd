#!/usr/bin/env bash
# Short GPU call (device time is scarce): fixed-sphere drag at a = 4, 6, 8 dp (same physical size,
# density diffusion off) and the settling tube at a = 4, 6 dp to 0.15 s (dummy walls). After
# ../shared/gpu/stage's two calls; outputs to $OUT.
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$OUT/card.txt"
for a in 4 6 8; do
  timeout 150 python3 benchmarks/sphere_drag_periodic.py --device cuda:0 --a-dp $a --l-dp $((6 * a)) \
    --dp $(python3 -c "print(0.04 / $a)") --t-end 0.05 --set solver.density_diffusion=none \
    --out "$OUT/sphere_drag_a${a}_gpu.json" 2>&1 | grep -v "^Warp\|^Module" | tail -3
done
timeout 300 python3 benchmarks/stokes_settling.py --device cuda:0 --a-dp 4 6 --t-end 0.15 \
  --set solver.boundary_model=dummy --set solver.density_diffusion=none \
  --out "$OUT/stokes_settling_gpu.json" 2>&1 | grep -v "^Warp\|^Module" | tail -4
