"""Plotting helpers every figure uses: matplotlib without a display, fixed margins and an
atomic PNG save.  The figures themselves live with what they draw."""
from __future__ import annotations

import os


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


# Margins in inches, the same for every figure: tight_layout measured every tick label
# again for each figure and took about 40 % of the drawing time.  These fit tick labels of
# seven characters and a y label beside them (matplotlib moves longer numbers into the
# axis's offset text).
MARGINS_IN = {"left": 0.95, "right": 0.2, "bottom": 0.55, "top": 0.4, "between": 0.2}


def fixed_layout(fig, rows: int = 1) -> None:
    """Place the axes of a figure with `rows` stacked panels at fixed margins."""
    w, h = fig.get_size_inches()
    m = MARGINS_IN
    fig.subplots_adjust(left=m["left"] / w, right=1.0 - m["right"] / w, bottom=m["bottom"] / h,
                        top=1.0 - m["top"] / h,
                        hspace=m["between"] * rows / max(h - m["bottom"] - m["top"], 1e-3))


def save_figure(plt, fig, path: str) -> str:
    """Save atomically (a temporary name, then a rename) and close.  PNG's fastest zlib level:
    the files are line art, about a third larger than at the default level, and written in
    a fifth of the time."""
    tmp = os.path.join(os.path.dirname(path), f".tmp-{os.getpid()}-{os.path.basename(path)}")
    fig.savefig(tmp, dpi=120, format="png", pil_kwargs={"compress_level": 1})
    plt.close(fig)
    os.replace(tmp, path)
    return path


def finish_axes(plt, fig, ax, xlabel, ylabel, title, path) -> str:
    """Label, grid, legend and an atomic save; returns the path."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fixed_layout(fig)
    return save_figure(plt, fig, path)
