"""The companion's one figure style and palette, and saving figures as PNG + PDF."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from uavterrain.core import paths
VIEW_COLORS = {"ugv": "#d95f02", "uav": "#1b6ca8"}
#: one colour per terrain (the rows of Table I) plus the campus
TERRAIN_COLORS = {
    "quarry": "#a6761d", "trails": "#7570b3", "mossy": "#2ca25f", "gravel": "#666666",
    "vegetation": "#66a61e", "campus": "#e7298a",
}


def style_path() -> Path:
    return Path(str(resources.files("uavterrain.core") / "styles" / "paper.mplstyle"))


def use_style() -> None:
    """Apply the companion's matplotlib style."""
    import matplotlib.pyplot as plt

    plt.style.use(style_path())


def save_figure(fig, name: str, root: Path | None = None) -> list[Path]:
    """Save ``fig`` as ``figures/<name>.png`` and ``.pdf``; return both paths."""
    folder = paths.figures_dir(root)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix in (".png", ".pdf"):
        target = folder / f"{name}{suffix}"
        # a PDF stamps its creation time by default: the same figure would get a new DVC hash
        # on every run
        fig.savefig(target, metadata={"CreationDate": None} if suffix == ".pdf" else None)
        written.append(target)
    return written
