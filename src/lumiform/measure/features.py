"""ISO 25178-2 feature parameters: watershed segmentation into hills and dales, Wolf pruning.

Heights are relative to the mean of the valid pixels; NaN pixels belong to no motif.

Segmentation (ISO 25178-2:2021 §5.3, 8-connected)
--------------------------------------------------
Dales are the catchment basins of ``z``, hills those of ``−z``. Every valid pixel
drains to its lowest valid 8-neighbour if that is strictly lower; a pixel without
one is a sink, and 8-connected sinks (equal heights) form one local minimum. Each
pixel belongs to the minimum its steepest-descent path ends in (paths followed by
memoised paths). The **saddle** between two adjacent basins is the lowest
``max(z_p, z_q)`` over their 8-neighbour pixel pairs ``p, q`` across the boundary.

Wolf pruning (ISO 25178-2:2021 §5.4, Table 2; default 5 % of Sz)
-----------------------------------------------------------------
A motif's local depth is its lowest bounding saddle minus its pit. Wolf pruning
repeatedly merges the motif of least depth into the neighbour across that saddle
until every depth is at least the threshold. This is computed in one pass over the
saddles in ascending order (a merge tree): when two groups of basins first meet at
a saddle ``s``, the group whose lowest pit is higher is the younger; if
``s − its pit`` is below the threshold its motif is merged into the motif across
the saddle, otherwise it stays a significant motif with that depth. The motif of
least depth is always a younger group at its lowest saddle, so the result is the
same partition as the repeated merges (up to ties in height).

Attributes and statistics (ISO 25178-2:2021 §5.8, Table 3 defaults)
-------------------------------------------------------------------
* ``Spd`` (``Svd``): significant hills (dales) per mm² of valid area, all motifs.
* ``Spc`` (``Svc``): mean over the significant peaks (pits) of the mean curvature
  ``−½ (∂²z/∂x² + ∂²z/∂y²)`` from central second differences at the peak pixel (a
  peak on the map edge or beside an invalid pixel has none and is left out).
  Peaks are convex, so Spc > 0; pits concave, Svc < 0.
* ``S5p`` (``S5v``): mean height (depth) of the five highest peaks (deepest pits),
  fewer if fewer exist; ``S10z = S5p + S5v``.
* ``Sha`` (``Sda``): mean area of the closed hills (dales), those not touching the
  map edge or an invalid pixel.

``exclude_edge`` overrides the "all" / "closed" defaults for every parameter
(``True``: only closed motifs everywhere, as surfalize 0.19 does).

References
----------
ISO 25178-2:2021, Geometrical product specifications (GPS) — Surface texture:
Areal — Part 2, clause 5 (feature characterisation).
K. J. Wolf, "Pruning the change tree", and its use in surface metrology:
P. J. Scott, "Pattern analysis and metrology: the extraction of stable features from
observable measurements", Proc. R. Soc. Lond. A 460 (2004) 2845–2864,
doi:10.1098/rspa.2004.1291.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numba import njit, types
from numba.typed import Dict
from scipy import ndimage

from lumiform._checks import check_any_valid, check_positive
from lumiform.errors import InputError
from lumiform.types import HeightMap

__all__ = ["FeatureParameters", "Segmentation", "feature_parameters", "segment_motifs"]

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class Segmentation:
    """Significant motifs of one kind (dales or hills) after Wolf pruning.

    Attributes
    ----------
    labels : numpy.ndarray of int, shape (H, W)
        Motif index 0…n−1 of each valid pixel, −1 on invalid pixels.
    extremum_px : numpy.ndarray of int, shape (n, 2)
        ``(row, col)`` of each motif's pit (dales) or peak (hills).
    extremum_mm : numpy.ndarray, shape (n,)
        Height of that point relative to the mean plane, in mm.
    area_mm2 : numpy.ndarray, shape (n,)
        Area of each motif.
    closed : numpy.ndarray of bool, shape (n,)
        Motifs that touch neither the map edge nor an invalid pixel.
    kind : str
        ``"dales"`` or ``"hills"``.
    threshold_mm : float
        Wolf pruning height.
    """

    labels: np.ndarray
    extremum_px: np.ndarray
    extremum_mm: np.ndarray
    area_mm2: np.ndarray
    closed: np.ndarray
    kind: str
    threshold_mm: float

    @property
    def count(self) -> int:
        """Number of significant motifs."""
        return int(self.extremum_mm.size)


@dataclass(frozen=True)
class FeatureParameters:
    """ISO 25178-2 feature parameters.

    Attributes
    ----------
    spd_per_mm2, svd_per_mm2 : float
        Density of peaks (significant hills) and of pits (dales).
    spc_per_mm, svc_per_mm : float
        Arithmetic mean peak and pit curvature (NaN without any).
    s5p_mm, s5v_mm, s10z_mm : float
        Five-point peak height, five-point pit depth, ten-point height.
    sha_mm2, sda_mm2 : float
        Mean hill and dale area of the closed motifs (NaN without any).
    n_hills, n_dales : int
        Significant motifs found.
    pruning_pct : float
        Wolf pruning threshold as % of Sz.
    exclude_edge : bool or None
        None for the ISO defaults (all motifs for Spd, Spc, S5p; closed for Sha, Sda).
    """

    spd_per_mm2: float
    svd_per_mm2: float
    spc_per_mm: float
    svc_per_mm: float
    s5p_mm: float
    s5v_mm: float
    s10z_mm: float
    sha_mm2: float
    sda_mm2: float
    n_hills: int
    n_dales: int
    pruning_pct: float
    exclude_edge: bool | None

    def as_rows(self) -> list[tuple[str, float, str]]:
        """``(symbol, value, unit)`` rows for tables."""
        return [
            ("Spd", self.spd_per_mm2, "1/mm²"),
            ("Spc", self.spc_per_mm, "1/mm"),
            ("S5p", self.s5p_mm, "mm"),
            ("S5v", self.s5v_mm, "mm"),
            ("S10z", self.s10z_mm, "mm"),
            ("Sha", self.sha_mm2, "mm²"),
            ("Sda", self.sda_mm2, "mm²"),
        ]


# --------------------------------------------------------------------------- kernels


@njit(cache=True, nogil=True)
def _descent(h: np.ndarray, valid: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Flat index of each pixel's lowest strictly lower valid 8-neighbour (itself if none)."""
    H, W = h.shape
    target = np.empty(H * W, dtype=np.int64)
    for r in range(H):
        for c in range(W):
            i = r * W + c
            target[i] = i
            if not valid[r, c]:
                continue
            best = h[r, c]
            for dr in (-1, 0, 1):
                rr = r + dr
                if rr < 0 or rr >= H:
                    continue
                for dc in (-1, 0, 1):
                    cc = c + dc
                    if cc < 0 or cc >= W or (dr == 0 and dc == 0) or not valid[rr, cc]:
                        continue
                    if h[rr, cc] < best:
                        best = h[rr, cc]
                        target[i] = rr * W + cc
    return target


@njit(cache=True, nogil=True)
def _follow(target: np.ndarray, seed: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Seed label at the end of each pixel's descent path (paths memoised)."""
    n = target.size
    out = seed.copy()
    path = np.empty(n, dtype=np.int64)
    for i in range(n):
        if out[i] != 0 or target[i] == i:
            continue
        k = 0
        j = i
        while out[j] == 0 and target[j] != j:
            path[k] = j
            k += 1
            j = target[j]
        label = out[j]
        for m in range(k):
            out[path[m]] = label
    return out


def _basins(h: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Steepest-descent catchment basins of `h` (invalid pixels: label −1).

    Returns the labels (0…n−1), a flat index of one sink pixel per basin, and n.
    """
    target = _descent(h, valid)
    flat = np.arange(h.size)
    sink = valid.ravel() & (target == flat)
    seeds, n = ndimage.label(sink.reshape(h.shape), structure=_EIGHT)
    labels = _follow(target, seeds.ravel().astype(np.int64)).reshape(h.shape) - 1
    labels = np.where(valid, labels, -1)
    first_sink = np.full(n, -1, dtype=np.int64)
    seed_flat = seeds.ravel()
    where = np.flatnonzero(seed_flat)
    first_sink[seed_flat[where[::-1]] - 1] = where[::-1]  # the first pixel of each seed
    return labels, first_sink, int(n)


@njit(cache=True, nogil=True)
def _boundary_pairs(
    labels: np.ndarray, h: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Adjacent basin pairs ``a < b`` and their saddle: the lowest ``max(h_p, h_q)``."""
    H, W = labels.shape
    lowest = Dict.empty(key_type=types.int64, value_type=types.float64)
    for r in range(H):
        for c in range(W):
            la = labels[r, c]
            if la < 0:
                continue
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                rr, cc = r + dr, c + dc
                if rr >= H or cc < 0 or cc >= W:
                    continue
                lb = labels[rr, cc]
                if lb < 0 or lb == la:
                    continue
                key = min(la, lb) * n + max(la, lb)
                height = max(h[r, c], h[rr, cc])
                if key in lowest:
                    if height < lowest[key]:
                        lowest[key] = height
                else:
                    lowest[key] = height
    m = len(lowest)
    a = np.empty(m, dtype=np.int64)
    b = np.empty(m, dtype=np.int64)
    s = np.empty(m, dtype=np.float64)
    k = 0
    for key, height in lowest.items():
        a[k] = key // n
        b[k] = key % n
        s[k] = height
        k += 1
    return a, b, s


def _saddles(
    labels: np.ndarray, h: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Adjacent basin pairs and their saddle heights, ascending."""
    a, b, s = _boundary_pairs(labels, h, n)
    order = np.lexsort((b, a, s))  # ties in height in a fixed order
    return a[order], b[order], s[order]


@njit(cache=True, nogil=True)
def _wolf_prune(
    edge_a: np.ndarray, edge_b: np.ndarray, saddle: np.ndarray, pit: np.ndarray, threshold: float
) -> np.ndarray:  # pragma: no cover - compiled; covered through feature_parameters
    """Motif root of each basin after Wolf pruning (merge tree over ascending saddles)."""
    n = pit.size
    group = np.arange(n)  # union-find of basins met so far
    motif = np.arange(n)  # union-find of basins merged into one motif
    group_pit = pit.copy()
    group_motif = np.arange(n)

    for k in range(edge_a.size):
        a, b = edge_a[k], edge_b[k]
        ra = a
        while group[ra] != ra:
            group[ra] = group[group[ra]]
            ra = group[ra]
        rb = b
        while group[rb] != rb:
            group[rb] = group[group[rb]]
            rb = group[rb]
        if ra == rb:
            continue
        # the younger group has the higher pit; ties go to the higher basin index
        if group_pit[ra] > group_pit[rb] or (group_pit[ra] == group_pit[rb] and ra > rb):
            young, old, across = ra, rb, b
        else:
            young, old, across = rb, ra, a
        if saddle[k] - group_pit[young] < threshold:
            m = across
            while motif[m] != m:
                motif[m] = motif[motif[m]]
                m = motif[m]
            motif[group_motif[young]] = m
        group[young] = old

    for i in range(n):
        m = i
        while motif[m] != m:
            m = motif[m]
        motif[i] = m
    return motif


# --------------------------------------------------------------------------- public


def _centred(heightmap: HeightMap) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(heightmap, HeightMap):
        raise InputError(
            f"`heightmap` must be a lumiform.types.HeightMap; got {type(heightmap).__name__}."
        )
    valid = heightmap.mask
    check_any_valid(valid, "the height map", "feature parameters need at least one")
    z = heightmap.z_mm.astype(np.float64)
    return np.where(valid, z - float(z[valid].mean()), np.nan), valid


def _check_pruning(pruning_pct: float) -> float:
    value = check_positive(pruning_pct, "pruning_pct", allow_zero=True)
    if value >= 100:
        raise InputError(
            f"`pruning_pct` is the Wolf pruning height in % of Sz and must be below 100; "
            f"got {pruning_pct!r}."
        )
    return value


def _segment(
    zc: np.ndarray, valid: np.ndarray, pixel_size_mm: tuple[float, float], kind: str, pct: float
) -> Segmentation:
    sz = float(np.nanmax(zc) - np.nanmin(zc))
    threshold = pct / 100.0 * sz
    h = zc if kind == "dales" else -zc
    basin, sink_px, n = _basins(h, valid)
    a, b, s = _saddles(basin, h, n)
    pit = h.ravel()[sink_px]  # every pixel of a sink is at the basin's lowest height
    root = _wolf_prune(a, b, s, np.ascontiguousarray(pit, dtype=np.float64), threshold)
    roots, motif_of_basin = np.unique(root, return_inverse=True)
    labels = np.where(valid, motif_of_basin[np.maximum(basin, 0)], -1)
    m = roots.size
    # a motif's extremum is the sink of its root basin (the deepest of the merged ones)
    extremum_px = np.stack(np.unravel_index(sink_px[roots], h.shape), axis=1).astype(np.intp)
    extremum = zc[extremum_px[:, 0], extremum_px[:, 1]] if m else np.empty(0)
    counts = np.bincount(labels[valid], minlength=m)
    # a motif touching the map edge or an invalid pixel is open (incomplete)
    if valid.all():
        edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    else:
        edge = labels[~ndimage.binary_erosion(valid, structure=_EIGHT, border_value=0) & valid]
    touching = np.zeros(m, dtype=bool)
    touching[np.unique(edge)] = True
    dx, dy = pixel_size_mm
    return Segmentation(
        labels=labels,
        extremum_px=extremum_px,
        extremum_mm=np.asarray(extremum, dtype=np.float64),
        area_mm2=counts * dx * dy,
        closed=~touching,
        kind=kind,
        threshold_mm=threshold,
    )


def segment_motifs(
    heightmap: HeightMap, /, *, kind: str = "hills", pruning_pct: float = 5.0
) -> Segmentation:
    """Watershed segmentation into hills or dales with Wolf pruning.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.
    kind : {"hills", "dales"}
        Segment the hills (basins of −z) or the dales (basins of z).
    pruning_pct : float
        Wolf pruning height as a percentage of Sz (ISO default 5).

    Returns
    -------
    Segmentation

    Raises
    ------
    InputError
        No valid pixel, an unknown `kind`, `pruning_pct` outside [0, 100).

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((40, 80), (0.1, 0.1))
    >>> z = np.exp(-((x + 2) ** 2 + y**2)) + np.exp(-((x - 2) ** 2 + y**2))  # two bumps
    >>> segment_motifs(HeightMap(z, (0.1, 0.1)), kind="hills").count
    2
    """
    if kind not in ("hills", "dales"):
        raise InputError(f"`kind` must be 'hills' or 'dales'; got {kind!r}.")
    pct = _check_pruning(pruning_pct)
    zc, valid = _centred(heightmap)
    return _segment(zc, valid, heightmap.pixel_size_mm, kind, pct)


def _curvature(zc: np.ndarray, px: np.ndarray, pixel_size_mm: tuple[float, float]) -> np.ndarray:
    """Mean curvature −½(z_xx + z_yy) at pixels `px`; NaN where a neighbour is missing."""
    dx, dy = pixel_size_mm
    H, W = zc.shape
    r, c = px[:, 0], px[:, 1]
    inner = (r > 0) & (r < H - 1) & (c > 0) & (c < W - 1)
    r, c = r[inner], c[inner]
    zxx = (zc[r, c + 1] - 2 * zc[r, c] + zc[r, c - 1]) / dx**2
    zyy = (zc[r + 1, c] - 2 * zc[r, c] + zc[r - 1, c]) / dy**2
    out = -0.5 * (zxx + zyy)
    return out[np.isfinite(out)]


def _mean_or_nan(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else float("nan")


def feature_parameters(
    heightmap: HeightMap, /, *, pruning_pct: float = 5.0, exclude_edge: bool | None = None
) -> FeatureParameters:
    """Spd, Svd, Spc, Svc, S5p, S5v, S10z, Sha, Sda by watershed segmentation.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface; NaN pixels belong to no motif.
    pruning_pct : float
        Wolf pruning height in % of Sz (ISO 25178-2 default 5).
    exclude_edge : bool, optional
        None: the ISO defaults (all motifs for Spd, Svd, Spc, Svc, S5p, S5v; closed
        motifs for Sha, Sda). True: closed motifs only, everywhere. False: all motifs,
        everywhere.

    Returns
    -------
    FeatureParameters

    Raises
    ------
    InputError
        No valid pixel, `pruning_pct` outside [0, 100).

    Notes
    -----
    Segmentation, pruning and attributes in the module docstring. Densities are per
    mm² of valid area.

    References
    ----------
    ISO 25178-2:2021 clause 5; Scott 2004, doi:10.1098/rspa.2004.1291.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((41, 81), (0.1, 0.1))
    >>> z = np.exp(-((x + 2) ** 2 + y**2) / 0.5) + np.exp(-((x - 2) ** 2 + y**2) / 0.5)
    >>> par = feature_parameters(HeightMap(z, (0.1, 0.1)))
    >>> par.n_hills, round(par.spc_per_mm, 1)  # −½∇²z at the top of exp(−r²/0.5): 4
    (2, 4.0)
    """
    if exclude_edge is not None and not isinstance(exclude_edge, bool):
        raise InputError(f"`exclude_edge` must be None, True or False; got {exclude_edge!r}.")
    pct = _check_pruning(pruning_pct)
    zc, valid = _centred(heightmap)
    px = heightmap.pixel_size_mm
    # the two segmentations are independent and their kernels release the GIL
    with ThreadPoolExecutor(max_workers=2) as pool:
        hills_job = pool.submit(_segment, zc, valid, px, "hills", pct)
        dales = _segment(zc, valid, px, "dales", pct)
        hills = hills_job.result()
    area = float(valid.sum()) * px[0] * px[1]

    def chosen(seg: Segmentation, default_closed: bool) -> np.ndarray:
        closed_only = default_closed if exclude_edge is None else exclude_edge
        return seg.closed if closed_only else np.ones(seg.count, dtype=bool)

    peaks, pits = chosen(hills, False), chosen(dales, False)
    peak_height = np.sort(hills.extremum_mm[peaks])[::-1][:5]
    pit_depth = np.sort(-dales.extremum_mm[pits])[::-1][:5]
    s5p, s5v = _mean_or_nan(peak_height), _mean_or_nan(pit_depth)
    return FeatureParameters(
        spd_per_mm2=int(peaks.sum()) / area,
        svd_per_mm2=int(pits.sum()) / area,
        spc_per_mm=_mean_or_nan(_curvature(zc, hills.extremum_px[peaks], px)),
        svc_per_mm=_mean_or_nan(_curvature(zc, dales.extremum_px[pits], px)),
        s5p_mm=s5p,
        s5v_mm=s5v,
        s10z_mm=s5p + s5v,
        sha_mm2=_mean_or_nan(hills.area_mm2[chosen(hills, True)]),
        sda_mm2=_mean_or_nan(dales.area_mm2[chosen(dales, True)]),
        n_hills=hills.count,
        n_dales=dales.count,
        pruning_pct=pct,
        exclude_edge=exclude_edge,
    )
