"""auvdp: dynamic positioning of an AUV with Lyapunov-based NMPC (Shen and Shi)."""

__version__ = "0.1.0"
