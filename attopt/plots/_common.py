"""What every plot module shares: matplotlib's pyplot on the file-only Agg backend, and saving
a figure (PNG, 110 dpi) then closing it."""
from __future__ import annotations

__all__ = ["pyplot", "save"]


def pyplot():
    """``matplotlib.pyplot`` with the Agg backend (no display needed; imported on first use)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save(fig, path, tight: bool = True):
    """Write ``fig`` to ``path`` (after ``tight_layout`` unless ``tight`` is False), close it,
    return ``path``."""
    plt = pyplot()
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
