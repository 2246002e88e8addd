"""lavastruct: Weakly-Compressible SPH lava on structures, on NVIDIA Warp (GPU or CPU)."""

__version__ = "0.1.0"
