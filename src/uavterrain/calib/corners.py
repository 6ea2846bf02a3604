"""Chessboard inner corners in an image: detection, sub-pixel refinement, board numbering.

The refinement window follows the board as it is seen: each corner's ``cv2.cornerSubPix``
half-window is a fraction of its *local spacing*, the smallest distance from the corner to a grid
line that does not pass through it. Those lines are the far sides of its (up to four) adjacent
squares; at the border they include the board's printed outer edge, extrapolated one square out.
Near the rim of a wide lens (k1 ≈ −0.3) the outer squares are squeezed to a fraction of their
inner neighbours, and a window sized from the inner square (the former rule, half-window = 0.5 x
the local square height) takes in the board's edge and drags the corner by many pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

SQRT2 = float(np.sqrt(2.0))


@dataclass(frozen=True)
class Board:
    """``cols x rows`` inner corners of ``square_m``; printed face ``thickness_m`` above ground."""

    cols: int
    rows: int
    square_m: float
    thickness_m: float = 0.0

    def corners_board(self) -> np.ndarray:
        """(cols*rows, 3) inner corners in the board frame (m), detection order ``j*cols + i``."""
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.column_stack([(i.ravel() - (self.cols - 1) / 2) * self.square_m,
                                (j.ravel() - (self.rows - 1) / 2) * self.square_m,
                                np.zeros(i.size)])


def canonical_order(gray: np.ndarray, corners: np.ndarray, board: Board) -> np.ndarray | None:
    """(N, 2) pixels reordered to the board's own numbering, or None if it cannot be told.

    OpenCV may return the grid mirrored or turned by 180°. Seen from above, a face-up board
    turns from its x axis to its y axis counter-clockwise on the screen, which is a negative
    shoelace area in pixel coordinates (v down): a positive one is a mirror, undone by reversing
    the rows. Then the interior squares with ``i + j`` even must be the dark ones; if they are
    light, the grid is turned by 180° (``cols + rows`` odd makes that test decisive).
    """
    g = np.asarray(corners, dtype=np.float64).reshape(board.rows, board.cols, 2)
    quad = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]])
    area = 0.5 * np.sum(quad[:, 0] * np.roll(quad[:, 1], -1) - np.roll(quad[:, 0], -1) * quad[:, 1])
    if area > 0:
        g = g[::-1]
    centres = 0.25 * (g[:-1, :-1] + g[1:, :-1] + g[:-1, 1:] + g[1:, 1:])
    values = cv2.remap(gray.astype(np.float32), centres[..., 0].astype(np.float32),
                       centres[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    j, i = np.mgrid[0:board.rows - 1, 0:board.cols - 1]
    even = (i + j) % 2 == 0
    contrast = float(values[~even].mean() - values[even].mean())
    spread = float(np.std(values))
    if spread == 0 or abs(contrast) < 0.5 * spread:
        return None
    if contrast < 0:
        g = g[::-1, ::-1]
    return g.reshape(-1, 2)


def detect_corners(image: np.ndarray, board: Board, upsample_factors: tuple[int, ...] = (2, 3, 1),
                   window_frac: float = 0.3, min_window_px: int = 3) -> np.ndarray | None:
    """(cols*rows, 2) pixels of the inner corners in the board's numbering, or None.

    ``image``: (H, W, 3) RGB or (H, W) grey uint8. Small, slanted squares (a few pixels deep at a
    distance) defeat the detector's quad finder, so it runs on the image enlarged by each factor
    in turn until the board is found. The corners are refined on the image at its own scale
    (:func:`refine_corners`).
    """
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    for factor in upsample_factors:
        big = gray if factor == 1 else cv2.resize(gray, None, fx=factor, fy=factor,
                                                  interpolation=cv2.INTER_CUBIC)
        found, corners = cv2.findChessboardCorners(big, (board.cols, board.rows), flags)
        if found:
            break
    else:
        return None
    # cv2.resize keeps pixel centres at integers on both grids: x = (X + 0.5) / f - 0.5
    pts = (corners.reshape(-1, 2).astype(np.float64) + 0.5) / factor - 0.5
    refined = refine_corners(gray, pts.reshape(board.rows, board.cols, 2), window_frac,
                             min_window_px)
    return canonical_order(gray, refined.reshape(-1, 2), board)


def _pad_outward(grid: np.ndarray, axis: int) -> np.ndarray:
    """``grid`` with one row/column more at each end along ``axis``: the board's outer edge.

    The step out of the border is extrapolated quadratically from the two steps inside it (so a
    spacing that shrinks towards the rim keeps shrinking), its length held within 0.5-1.5 x the
    inner step where three points are a poor guide.
    """
    g = np.moveaxis(grid, axis, 0)
    ends = []
    for e0, e1, e2 in ((g[0], g[1], g[2 if len(g) > 2 else 1]),
                       (g[-1], g[-2], g[-3 if len(g) > 2 else -2])):
        inner = e1 - e0
        out = (e0 - e1) - (inner - (e2 - e1)) if len(g) > 2 else -inner
        n_in = np.linalg.norm(inner, axis=-1, keepdims=True)
        n_out = np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-9)
        if len(g) > 2:
            # an extrapolated step pointing back inside is no guide: fall back to the inner one
            out = np.where(np.sum(out * -inner, axis=-1, keepdims=True) > 0, out, -inner)
            n_out = np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-9)
        out = out / n_out * np.clip(n_out, 0.5 * n_in, 1.5 * n_in)
        ends.append(e0 + out)
    return np.moveaxis(np.concatenate([ends[0][None], g, ends[1][None]]), 0, axis)


def corner_spacing_px(grid: np.ndarray) -> np.ndarray:
    """(rows, cols) px: each corner's distance to the nearest grid line not through it.

    ``grid``: (rows, cols, 2) pixels, rows >= 2 and cols >= 2. For each of the four squares that
    meet at a corner (the outer ones extrapolated to the board's printed edge), the corner's
    distance to the square's two far sides is that parallelogram's height over each side; the
    smallest of the eight is the corner's spacing.
    """
    p = _pad_outward(_pad_outward(np.asarray(grid, np.float64), 1), 0)
    c = p[1:-1, 1:-1]
    steps = [p[1:-1, 2:] - c, p[1:-1, :-2] - c, p[2:, 1:-1] - c, p[:-2, 1:-1] - c]
    norms = [np.maximum(np.linalg.norm(s, axis=-1), 1e-9) for s in steps]
    heights = []
    for a in (0, 1):          # along i: right, left
        for b in (2, 3):      # along j: down, up
            area = np.abs(steps[a][..., 0] * steps[b][..., 1] - steps[a][..., 1] * steps[b][..., 0])
            heights += [area / norms[a], area / norms[b]]
    return np.min(heights, axis=0)


def corner_windows_px(grid: np.ndarray, window_frac: float, min_window_px: int) -> np.ndarray:
    """(rows, cols) int: the ``cv2.cornerSubPix`` half-window of each corner, px.

    ``window_frac`` x :func:`corner_spacing_px`, at least ``min_window_px``, and never so large
    that the window's own corners (``w√2`` away) reach the nearest grid line not through the
    corner; at least 1 (a 3 x 3 window).
    """
    spacing = corner_spacing_px(grid)
    win = np.maximum(np.floor(window_frac * spacing), min_window_px)
    return np.maximum(np.minimum(win, np.floor(spacing / SQRT2)), 1).astype(int)


def refine_corners(gray: np.ndarray, grid: np.ndarray, window_frac: float = 0.3,
                   min_window_px: int = 3) -> np.ndarray:
    """(rows, cols, 2) pixels refined by ``cv2.cornerSubPix``, each with its own window.

    A board on the ground is seen at grazing angles: its far squares are a few pixels deep and
    sheared, its near ones tens of pixels; a board filling a wide-angle frame has its rim squares
    squeezed. One window size would either take in a neighbouring edge or starve a large square,
    so each corner gets :func:`corner_windows_px`.
    """
    rows, cols = grid.shape[:2]
    win = corner_windows_px(grid, window_frac, min_window_px).ravel()
    pts = grid.reshape(-1, 2).astype(np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    for w in np.unique(win):
        sel = win == w
        pts[sel] = cv2.cornerSubPix(gray, pts[sel].reshape(-1, 1, 2).copy(), (int(w), int(w)),
                                    (-1, -1), criteria).reshape(-1, 2)
    return pts.reshape(rows, cols, 2).astype(np.float64)
