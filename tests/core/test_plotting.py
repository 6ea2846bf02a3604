"""Figures: one style, and files that do not change when the figure does not."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from uavterrain.core.plotting import figure_paths, save_figure, use_style  # noqa: E402


def test_saving_the_same_figure_twice_writes_the_same_bytes(tmp_path) -> None:
    """DVC hashes the figures: a PDF stamped with its creation time would look changed on every
    run of an unchanged stage."""
    use_style()
    fig, ax = plt.subplots()
    ax.plot([0, 1, 2], [1, 0, 2])
    # nothing returned: a notebook cell ending with the call shows the figure, not its paths
    assert save_figure(fig, "curve", root=tmp_path) is None
    save_figure(fig, "curve", root=tmp_path / "again")
    first = [p.read_bytes() for p in figure_paths("curve", tmp_path)]
    second = [p.read_bytes() for p in figure_paths("curve", tmp_path / "again")]
    assert [p.suffix for p in figure_paths("curve", tmp_path)] == [".png", ".pdf"]
    # exploring a stage (recompute=False) draws without writing its outputs
    save_figure(fig, "other", root=tmp_path, write=False)
    plt.close(fig)
    assert first == second
    assert b"CreationDate" not in first[1]
    assert not any(p.exists() for p in figure_paths("other", tmp_path))
