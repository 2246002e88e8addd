"""The CUDA build of the step's kernels (CI has no GPU): every lavastruct kernel module, and the kernels
generated per scene (fluid_rates, boundary_state, the neighbour list), must compile for the lent cards
(sm_90: H100 and H200) with Warp's NVRTC, ahead of time and without a device. A construct that the CPU
backend accepts and CUDA code generation refuses fails here instead of on the first GPU call. Skipped
where the Warp build has no NVRTC for sm_90."""

import pytest
import warp as wp

ARCH = 90


def _nvrtc_archs():
    try:
        from warp._src.context import runtime

        wp.init()
        return set(runtime.nvrtc_supported_archs or ())
    except Exception:  # a Warp build without NVRTC, or a changed private API: nothing to check here
        return set()


@pytest.mark.skipif(ARCH not in _nvrtc_archs(), reason="this Warp build has no NVRTC for sm_90")
def test_kernels_compile_for_sm90(tmp_path):
    import lavastruct.coupling.kernels as CK
    import lavastruct.lava.cooling_radiation_convection as C
    import lavastruct.lava.heat_cleary_monaghan1999 as H
    import lavastruct.lava.yield_papanastasiou1987 as Y
    import lavastruct.solve.initial_guess as G
    import lavastruct.sph.fluid as F
    import lavastruct.sph.neighbours as N
    import lavastruct.sph.probes as PR
    import lavastruct.sph.viscous_implicit as VI
    from lavastruct.sph.kernels import DIFFUSION_FOURTAKAS

    modules = [N, VI, H, C, Y, CK, PR, G, F,
               N.make_neighbour_list(True).module, N.make_neighbour_list(False).module,
               F.make_fluid_rates(True, int(DIFFUSION_FOURTAKAS), True, True).module,
               F.make_fluid_rates(False, int(DIFFUSION_FOURTAKAS), False, False).module,
               F.make_boundary_state(True, int(F.NOSLIP_ADAMI), True).module,
               F.make_boundary_state(False, int(F.NOSLIP_MORRIS), False).module]
    for m in modules:
        paths = wp.compile_aot_module(m, arch=ARCH, module_dir=tmp_path, use_ptx=True)
        assert paths and all(p.is_file() and p.stat().st_size > 0 for p in paths), m
