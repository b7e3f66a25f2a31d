"""Normal integration: surface normals or gradients → height map.

Three published methods, dispatched by name through :data:`METHODS`:

``"fft"``
    Frankot & Chellappa (1988): least-squares projection of the gradient field
    onto integrable *periodic* surfaces, solved by the 2-D FFT.
``"dct"``
    Simchony, Chellappa & Shao (1990): the discrete Poisson equation with a
    Neumann boundary on the whole rectangle, diagonalised by the DCT-II.
``"poisson"``
    Least squares on the mask only (Quéau, Durou & Aujol 2018, Sec. 3): one
    finite-difference equation per pair of 4-neighbouring pixels that are both
    inside the mask, solved per connected component with scipy.sparse.

Frame (DESIGN.md): x to the right (increasing column), y up (decreasing row), z
toward the camera; ``p = ∂z/∂x = −n_x/n_z`` and ``q = ∂z/∂y = −n_y/n_z``. In
array terms ``∂z/∂col = p·dx`` and ``∂z/∂row = −q·dy``. The equations as
implemented are in ``docs/methods/normal_integration.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.fft as sfft
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy import ndimage

from lumiform._checks import as_float, check_choice, check_mask, check_positive, shape_str
from lumiform.errors import InputError

__all__ = ["METHODS", "integrate_gradients", "integrate_normals"]

#: Normals with ``n_z`` at or below this (slope steeper than 1000, within 0.06° of
#: grazing, or facing away from the camera) cannot be integrated and raise.
_MIN_NZ = 1e-3

#: Conjugate-gradient settings of the masked Poisson solver. With the DCT
#: preconditioner it converges in 1 (full mask) to ~20 iterations (compact masks
#: such as a disc or the vase). Thin, ragged masks (combs, spirals, speckle) make
#: the preconditioner poor, but they also make a sparse LU cheap, so after
#: `_CG_MAXITER` iterations SuperLU takes over (measured at 800×800 on 2 cores:
#: full mask 0.2–0.5 s, disc 0.7–2.8 s by CG; comb/speckle 1.8–3.3 s with the LU).
_CG_RTOL = 1e-12
_CG_MAXITER = 50

#: Each weighted solve of ``"bilateral"`` is done exactly, by a sparse LU of the
#: weighted Laplacian with one pixel per component fixed (SuperLU, MMD on AᵀA,
#: symmetric mode). On the 25k–57k-pixel DiLiGenT masks one factorisation takes
#: ~0.02–0.1 s on 2 cores. The earlier inner CG (Jacobi, rtol 1e-3, the reference
#: implementation's setting) left the low frequencies unconverged: on bear its
#: first (Poisson) iterate was 1.2 mm off where "poisson" gives 0.4 mm.
_BILATERAL_LU_OPTIONS: Mapping[str, Any] = MappingProxyType(
    {"permc_spec": "MMD_AT_PLUS_A", "diag_pivot_thresh": 0.0, "options": {"SymmetricMode": True}}
)

Solver = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- helpers


def _edge_rhs(
    grad_col: np.ndarray, grad_row: np.ndarray, h_edges: np.ndarray, v_edges: np.ndarray
) -> np.ndarray:
    """Right-hand side ``Aᵀb`` of the least-squares system on the given edges.

    One equation per edge: ``z[r, c+1] − z[r, c] = (g_c[r, c] + g_c[r, c+1]) / 2``
    for a horizontal edge (``h_edges``, shape (H, W−1)) and the same along rows
    for a vertical one (``v_edges``, shape (H−1, W)), in the gradients' dtype.
    ``Aᵀb`` is minus the
    discrete divergence of the edge gradients with zero flux across every missing
    edge — the Neumann boundary.
    """
    dtype = grad_col.dtype
    b_h = grad_col[:, :-1] + grad_col[:, 1:]
    b_h *= dtype.type(0.5)
    if not h_edges.all():
        b_h *= h_edges
    b_v = grad_row[:-1, :] + grad_row[1:, :]
    b_v *= dtype.type(0.5)
    if not v_edges.all():
        b_v *= v_edges
    rhs = np.zeros(grad_col.shape, dtype=dtype)
    rhs[:, 1:] += b_h
    rhs[:, :-1] -= b_h
    rhs[1:, :] += b_v
    rhs[:-1, :] -= b_v
    return rhs


def _neumann_eigenvalues(shape: tuple[int, int], dtype: Any = np.float64) -> np.ndarray:
    """Eigenvalues of the 5-point Neumann grid Laplacian ``AᵀA`` in the DCT-II basis."""
    key = (shape, np.dtype(dtype).str)
    cached = _EIGENVALUE_CACHE.get(key)
    if cached is not None:
        return cached
    H, W = shape
    lam_r = 2.0 - 2.0 * np.cos(np.pi * np.arange(H) / H)
    lam_c = 2.0 - 2.0 * np.cos(np.pi * np.arange(W) / W)
    lam = lam_r[:, None] + lam_c[None, :]
    lam[0, 0] = 1.0  # the constant mode; its coefficient is set to 0 (mean 0)
    lam = lam.astype(dtype)
    lam.flags.writeable = False
    if len(_EIGENVALUE_CACHE) >= 8:
        _EIGENVALUE_CACHE.clear()
    _EIGENVALUE_CACHE[key] = lam
    return lam


#: Neumann eigenvalues by (shape, dtype): a video stream integrates one shape repeatedly.
_EIGENVALUE_CACHE: dict[tuple[tuple[int, int], str], np.ndarray] = {}


def _dct_solve(rhs: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Solve ``AᵀA z = rhs`` on the full rectangle with mean(z) = 0 (in rhs's dtype)."""
    coef = sfft.dctn(rhs, type=2, norm="ortho", workers=-1, overwrite_x=True)
    coef /= lam
    coef[0, 0] = 0.0
    return sfft.idctn(coef, type=2, norm="ortho", workers=-1, overwrite_x=True)


def _finish(z: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """NaN outside `mask`, mean 0 over `mask`; float64."""
    if mask.all():
        z = z.astype(np.float64)
        z -= z.mean()
        return z
    out = np.full(z.shape, np.nan)
    out[mask] = z[mask] - z[mask].mean()
    return out


# --------------------------------------------------------------------------- methods


def _frankot_chellappa(grad_col: np.ndarray, grad_row: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Frankot & Chellappa (1988): periodic least squares by the FFT.

    ``Z = −j(ω_c G_c + ω_r G_r) / (ω_c² + ω_r²)`` with the forward DFT of
    numpy/scipy (kernel ``e^{−jωn}``), ``Z(0, 0) = 0``. The Nyquist wavenumber of
    an even-length axis is set to 0 (an odd derivative has no real value there).
    """
    H, W = grad_col.shape
    w_r = 2.0 * np.pi * sfft.fftfreq(H)
    w_c = 2.0 * np.pi * sfft.rfftfreq(W)
    if H % 2 == 0:
        w_r[H // 2] = 0.0
    if W % 2 == 0:
        w_c[-1] = 0.0
    w_r = w_r.astype(grad_col.dtype)[:, None]
    w_c = w_c.astype(grad_col.dtype)[None, :]
    G_c = sfft.rfft2(grad_col, workers=-1)
    G_r = sfft.rfft2(grad_row, workers=-1)
    denom = w_c**2 + w_r**2
    zero = denom == 0.0
    denom[zero] = 1.0
    denom = np.divide(-1.0, denom, out=denom)
    G_c *= w_c
    G_r *= w_r
    G_c += G_r
    G_c *= denom
    Z = G_c * G_c.dtype.type(1j)
    Z[zero] = 0.0
    z = sfft.irfft2(Z, s=(H, W), workers=-1)
    return _finish(z, mask)


def _dct_poisson(grad_col: np.ndarray, grad_row: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Simchony, Chellappa & Shao (1990): Neumann Poisson on the rectangle by DCT."""
    H, W = grad_col.shape
    rhs = _edge_rhs(
        grad_col, grad_row, np.ones((H, W - 1), dtype=bool), np.ones((H - 1, W), dtype=bool)
    )
    z = _dct_solve(rhs, _neumann_eigenvalues((H, W), rhs.dtype))
    return _finish(z, mask)


def _masked_poisson(grad_col: np.ndarray, grad_row: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Least squares on the mask's own edges, per 4-connected component.

    The normal equations ``L z = Aᵀb`` (``L`` the graph Laplacian of the mask's
    4-neighbour grid) are solved by conjugate gradients (``L`` applied on the image
    grid, no matrix stored) preconditioned with the
    DCT inverse of the bounding rectangle's Neumann Laplacian, projected to zero
    mean per component; a sparse LU with one pixel fixed per component is the
    fallback. Each component ends with mean 0. Pixels outside the mask take no
    part, so the work is done on the mask's bounding box only.
    """
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    if mask[box].shape != mask.shape:
        z = np.full(mask.shape, np.nan)
        z[box] = _masked_poisson(grad_col[box], grad_row[box], mask[box])
        return z
    H, W = mask.shape
    h_edges = mask[:, :-1] & mask[:, 1:]
    v_edges = mask[:-1, :] & mask[1:, :]
    rhs_img = _edge_rhs(grad_col, grad_row, h_edges, v_edges)

    n = int(mask.sum())
    index = np.full((H, W), -1, dtype=np.int64)
    index[mask] = np.arange(n)
    labels, n_comp = ndimage.label(mask)  # default structure = 4-connectivity
    comp = labels[mask] - 1
    comp_size = np.bincount(comp, minlength=n_comp).astype(np.float64)

    def center(x: np.ndarray) -> np.ndarray:
        return x - (np.bincount(comp, weights=x, minlength=n_comp) / comp_size)[comp]

    rhs = center(rhs_img[mask])  # exactly in the range of L (sums 0 per component)
    if not (h_edges.any() or v_edges.any()) or not np.any(rhs):
        return _finish(np.zeros((H, W)), mask)
    # L applied on the image grid (matrix-free: a few images of memory, where the
    # sparse matrix and its construction took several hundred MB at 1.3 MP)
    h_w, v_w = h_edges.astype(np.float64), v_edges.astype(np.float64)
    degree = np.zeros((H, W))
    degree[:, :-1] += h_w
    degree[:, 1:] += h_w
    degree[:-1, :] += v_w
    degree[1:, :] += v_w

    def laplacian(x: np.ndarray) -> np.ndarray:
        img = np.zeros((H, W))
        img[mask] = x
        out = degree * img
        out[:, :-1] -= h_w * img[:, 1:]
        out[:, 1:] -= h_w * img[:, :-1]
        out[:-1, :] -= v_w * img[1:, :]
        out[1:, :] -= v_w * img[:-1, :]
        return out[mask]

    lam = _neumann_eigenvalues((H, W))

    def precondition(r: np.ndarray) -> np.ndarray:
        img = np.zeros((H, W))
        img[mask] = center(r)
        return center(_dct_solve(img, lam)[mask])

    x, info = spla.cg(
        spla.LinearOperator((n, n), matvec=laplacian, dtype=np.float64),
        rhs,
        rtol=_CG_RTOL,
        maxiter=_CG_MAXITER,
        M=spla.LinearOperator((n, n), matvec=precondition, dtype=np.float64),
    )
    if info != 0:  # not converged: exact sparse LU, one pixel per component fixed at 0
        i = np.concatenate([index[:, :-1][h_edges], index[:-1, :][v_edges]])
        j = np.concatenate([index[:, 1:][h_edges], index[1:, :][v_edges]])
        deg = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
        L = sp.csr_matrix(
            (
                np.concatenate([deg.astype(np.float64), -np.ones(2 * i.size)]),
                (np.concatenate([np.arange(n), i, j]), np.concatenate([np.arange(n), j, i])),
            ),
            shape=(n, n),
        )
        anchors = np.zeros(n, dtype=bool)
        anchors[np.unique(comp, return_index=True)[1]] = True
        free = ~anchors
        x = np.zeros(n)
        if free.any():
            L_free = L[free][:, free].tocsc()
            lu = spla.splu(
                L_free,
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
            x[free] = lu.solve(rhs[free])
    z = np.full((H, W), np.nan)
    z[mask] = center(x)
    return z


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function ``1 / (1 + e^{−x})`` via tanh (no overflow for large |x|)."""
    return 0.5 + 0.5 * np.tanh(0.5 * x)


def _bilateral(
    grad_col: np.ndarray,
    grad_row: np.ndarray,
    mask: np.ndarray,
    *,
    confidence: np.ndarray | None = None,
    slope_scale: tuple[float, float] = (1.0, 1.0),
    k: float = 2.0,
    max_iter: int = 150,
    tol: float = 1e-4,
) -> np.ndarray:
    """Bilateral normal integration (Cao et al. 2022), iteratively reweighted.

    Every mask pixel ``i`` contributes a forward and a backward one-sided
    equation per axis, both with its own gradient ``g_i``:
    ``z[i+1] − z[i] = g_i`` (weight ``c_i (1 − w_i)``) and ``z[i] − z[i−1] = g_i``
    (weight ``c_i w_i``), where ``c_i`` is the `confidence` (the paper's ``ñ_z²``)
    and ``w_i = σ(k c_i (s² Δ⁺_i² − s² Δ⁻_i²))`` is recomputed from the current
    one-sided differences ``Δ±`` (``s`` = `slope_scale`, which turns a difference
    into a dimensionless slope; the factor ``c_i = ñ_z²`` compares the one-sided
    terms on the scale of their equations, ``ñ_z·slope``, as the reference
    implementation does — bare slopes blow up at silhouettes and mark smooth
    steep flanks as discontinuities). A pixel with only one neighbour along an axis
    keeps that one equation with full weight. Both equations of one edge share
    its unknowns, so each solve is a weighted graph Laplacian: edge weight
    ``a_e = c_i(1 − w_i) + c_j w_j`` and right-hand side
    ``c_i(1 − w_i) g_i + c_j w_j g_j``. With all ``w = ½`` and ``c = 1`` this is
    exactly the trapezoid system of ``"poisson"``; the first iterate (``w = ½``)
    keeps the confidences, so it equals ``"poisson"`` only where ``c`` is uniform.

    Each weighted system is solved exactly by a sparse LU with one pixel per
    component fixed (edge weights floored at 1e-9 of the largest, so saturated
    weights cannot disconnect a region). The loop stops when the relative
    change of the energy falls below `tol` or after `max_iter` solves. Each
    4-connected component ends with mean 0.
    """
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    conf_full = np.ones(mask.shape) if confidence is None else confidence
    if mask[box].shape != mask.shape:
        z = np.full(mask.shape, np.nan)
        z[box] = _bilateral(
            grad_col[box],
            grad_row[box],
            mask[box],
            confidence=conf_full[box],
            slope_scale=slope_scale,
            k=k,
            max_iter=max_iter,
            tol=tol,
        )
        return z
    H, W = mask.shape
    n = int(mask.sum())
    index = np.full((H, W), -1, dtype=np.int64)
    index[mask] = np.arange(n)
    h_edges = mask[:, :-1] & mask[:, 1:]
    v_edges = mask[:-1, :] & mask[1:, :]
    # (first, second) pixel of every edge: second = first + 1 along the axis
    axes = [
        (index[:, :-1][h_edges], index[:, 1:][h_edges], grad_col[mask], slope_scale[0]),
        (index[:-1, :][v_edges], index[1:, :][v_edges], grad_row[mask], slope_scale[1]),
    ]
    conf = conf_full[mask].astype(np.float64)
    labels, n_comp = ndimage.label(mask)
    comp = labels[mask] - 1
    comp_size = np.bincount(comp, minlength=n_comp).astype(np.float64)

    def center(x: np.ndarray) -> np.ndarray:
        return x - (np.bincount(comp, weights=x, minlength=n_comp) / comp_size)[comp]

    if not (axes[0][0].size or axes[1][0].size):
        return _finish(np.zeros((H, W)), mask)
    has = []
    for first, second, _, _ in axes:
        fwd = np.zeros(n, dtype=bool)
        fwd[first] = True
        bwd = np.zeros(n, dtype=bool)
        bwd[second] = True
        has.append((fwd, bwd))

    def backward_weights(z: np.ndarray | None) -> list[np.ndarray]:
        """Weight ``w`` of each pixel's backward equation per axis (1 − w forward)."""
        out = []
        for (first, second, _, scale), (fwd, bwd) in zip(axes, has, strict=True):
            w = np.where(bwd, 1.0, 0.0)
            both = fwd & bwd
            if z is None:
                w[both] = 0.5
            else:
                diff = (z[second] - z[first]) * scale
                d_fwd = np.zeros(n)
                d_fwd[first] = diff
                d_bwd = np.zeros(n)
                d_bwd[second] = diff
                # (ñ_z Δ)²: the one-sided residual scale of each equation, as in
                # the energy (not the bare slope, which explodes at silhouettes).
                w[both] = _sigmoid(k * conf[both] * (d_fwd[both] ** 2 - d_bwd[both] ** 2))
            out.append(w)
        return out

    def edge_terms(w_bwd: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per axis: weight of the forward and of the backward equation on each edge."""
        return [
            (conf[first] * (1.0 - w[first]), conf[second] * w[second])
            for (first, second, _, _), w in zip(axes, w_bwd, strict=True)
        ]

    def energy(z: np.ndarray, terms: list[tuple[np.ndarray, np.ndarray]]) -> float:
        total = 0.0
        for (first, second, g, _), (a_f, a_b) in zip(axes, terms, strict=True):
            diff = z[second] - z[first]
            total += float(a_f @ (diff - g[first]) ** 2 + a_b @ (diff - g[second]) ** 2)
        return total

    def solve(terms: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        i_all, j_all, a_all = [], [], []
        rhs = np.zeros(n)
        for (first, second, g, _), (a_f, a_b) in zip(axes, terms, strict=True):
            a = a_f + a_b
            s = a_f * g[first] + a_b * g[second]
            rhs += np.bincount(second, weights=s, minlength=n)
            rhs -= np.bincount(first, weights=s, minlength=n)
            i_all.append(first)
            j_all.append(second)
            a_all.append(a)
        i = np.concatenate(i_all)
        j = np.concatenate(j_all)
        # Saturated weights can cut every edge around a region; a floor far below
        # any real weight keeps the graph connected (its offset then follows its
        # neighbours) and the LU non-singular, without moving connected solutions.
        a = np.maximum(np.concatenate(a_all), 1e-9 * float(np.concatenate(a_all).max()))
        diag = np.bincount(i, weights=a, minlength=n) + np.bincount(j, weights=a, minlength=n)
        L = sp.csr_matrix(
            (
                np.concatenate([diag, -a, -a]),
                (np.concatenate([np.arange(n), i, j]), np.concatenate([np.arange(n), j, i])),
            ),
            shape=(n, n),
        )
        x = np.zeros(n)
        if free.any():
            lu = spla.splu(L[free][:, free].tocsc(), **_BILATERAL_LU_OPTIONS)
            x[free] = lu.solve(rhs[free])
        return center(x)

    anchors = np.zeros(n, dtype=bool)  # one pixel per component fixed at 0 (L is singular)
    anchors[np.unique(comp, return_index=True)[1]] = True
    free = ~anchors

    terms = edge_terms(backward_weights(None))
    z = solve(terms)
    e_prev = energy(z, terms)
    for _ in range(max_iter - 1):
        terms = edge_terms(backward_weights(z))
        z = solve(terms)
        e = energy(z, terms)
        if abs(e_prev - e) <= tol * max(e_prev, 1e-300):
            break
        e_prev = e
    out = np.full((H, W), np.nan)
    out[mask] = z
    return out


#: Integration methods by name (read-only). Each takes the array-axis gradients
#: ``(∂z/∂col, ∂z/∂row)`` in height units per pixel step (zero outside the mask)
#: and the mask, and returns z (NaN outside the mask, mean 0 over it).
METHODS: Mapping[str, Solver] = MappingProxyType(
    {
        "bilateral": _bilateral,
        "dct": _dct_poisson,
        "fft": _frankot_chellappa,
        "poisson": _masked_poisson,
    }
)

#: Keyword options by method (``options=`` of the public functions), with their
#: defaults; methods not listed take none. ``k``: sigmoid sharpness (per squared
#: slope), ``max_iter``: number of weighted solves at most, ``tol``: relative
#: energy change that stops the loop.
_OPTIONS: Mapping[str, Mapping[str, float | int]] = MappingProxyType(
    {"bilateral": MappingProxyType({"k": 2.0, "max_iter": 150, "tol": 1e-4})}
)


# --------------------------------------------------------------------------- validation


def _check_spacing(spacing: Any) -> tuple[float, float]:
    try:
        dx, dy = spacing
    except (TypeError, ValueError):
        raise InputError(
            f"`spacing` must be a pair (dx, dy): column width and row height; got {spacing!r}."
        ) from None
    return check_positive(dx, "spacing[0]"), check_positive(dy, "spacing[1]")


def _first_index(bad: np.ndarray) -> tuple[int, ...]:
    return tuple(int(k) for k in np.argwhere(bad)[0])


def _check_finite_in_mask(array: np.ndarray, mask: np.ndarray, name: str) -> None:
    bad = mask & ~np.isfinite(array)
    if bad.any():
        raise InputError(
            f"`{name}` holds {int(bad.sum())} NaN or infinite values inside `mask` "
            f"(first at (row, col) = {_first_index(bad)}). Set those pixels False in `mask` "
            f"(e.g. `mask & np.isfinite({name})`) or fill them before integrating."
        )


def _check_options(method: str, options: Any) -> dict[str, Any]:
    """Validate `options` for `method`; return them merged with the defaults."""
    defaults = _OPTIONS.get(method, {})
    if options is None:
        return dict(defaults)
    if not isinstance(options, Mapping):
        raise InputError(
            f"`options` must be a mapping of option names to values (or None); got {options!r}."
        )
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        takes = f"it takes {', '.join(repr(n) for n in defaults)}" if defaults else "it takes none"
        with_options = ", ".join(f"{m!r} ({', '.join(o)})" for m, o in _OPTIONS.items())
        raise InputError(
            f"`options` {', '.join(repr(str(n)) for n in unknown)} do not apply to method "
            f"{method!r}: {takes}. Methods with options: {with_options}."
        )
    out = dict(defaults)
    for name, value in options.items():
        if name == "max_iter":
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise InputError(f"`options['max_iter']` must be an integer >= 1; got {value!r}.")
            out[name] = int(value)
        else:
            out[name] = check_positive(value, f"options[{name!r}]")
    return out


def _check_intrinsics(intrinsics: Any) -> np.ndarray:
    """Validate a pinhole matrix ``[[f_x, s, c_x], [0, f_y, c_y], [0, 0, 1]]`` (pixels)."""
    K = as_float(intrinsics, "intrinsics").astype(np.float64)
    if K.shape != (3, 3):
        raise InputError(f"`intrinsics` must be a 3×3 matrix; got shape {shape_str(K.shape)}.")
    if not np.isfinite(K).all():
        raise InputError(f"`intrinsics` must be finite; got {K.tolist()}.")
    if (
        K[1, 0] != 0.0
        or K[2, 0] != 0.0
        or K[2, 1] != 0.0
        or K[2, 2] != 1.0
        or not (K[0, 0] > 0.0 and K[1, 1] > 0.0)
    ):
        raise InputError(
            "`intrinsics` must be a pinhole matrix [[f_x, s, c_x], [0, f_y, c_y], [0, 0, 1]] "
            f"with f_x, f_y > 0 (pixels); got {K.tolist()}."
        )
    return K


def _run(
    method: str,
    grad_col: np.ndarray,
    grad_row: np.ndarray,
    mask: np.ndarray,
    options: dict[str, Any],
    confidence: np.ndarray,
    slope_scale: tuple[float, float],
) -> np.ndarray:
    """Call the registered solver; ``"bilateral"`` also gets its weights and options."""
    if method == "bilateral":
        return _bilateral(
            grad_col,
            grad_row,
            mask,
            confidence=confidence,
            slope_scale=slope_scale,
            **options,
        )
    return METHODS[method](grad_col, grad_row, mask)


def _integrate(
    grad_x: np.ndarray,
    grad_y: np.ndarray,
    mask: np.ndarray,
    method: str,
    spacing: tuple[float, float],
    options: dict[str, Any],
) -> np.ndarray:
    """Convert frame gradients to array-axis steps and run the registered solver."""
    dx, dy = spacing
    # "dct" and "fft" keep float32 gradients in float32 (speed; see integrate_normals);
    # everything else is computed in float64.
    dtype = (
        np.float32 if (method in _FLOAT32_METHODS and grad_x.dtype == np.float32) else np.float64
    )
    if mask.all():
        grad_col = (grad_x * dtype(dx)).astype(dtype, copy=False)
        grad_row = (grad_y * dtype(-dy)).astype(dtype, copy=False)
    else:
        grad_col = np.where(mask, grad_x * dx, 0.0).astype(dtype, copy=False)
        grad_row = np.where(mask, -grad_y * dy, 0.0).astype(dtype, copy=False)
    confidence = np.empty(0)
    if method == "bilateral":  # the paper's ñ_z² = n_z² of the unit normal
        slope_col = np.asarray(grad_col, dtype=np.float64) / dx
        slope_row = np.asarray(grad_row, dtype=np.float64) / dy
        confidence = 1.0 / (1.0 + slope_col**2 + slope_row**2)
    return _run(method, grad_col, grad_row, mask, options, confidence, (1.0 / dx, 1.0 / dy))


def _integrate_perspective(
    normals: np.ndarray,
    mask: np.ndarray,
    method: str,
    intrinsics: np.ndarray,
    options: dict[str, Any],
) -> np.ndarray:
    """Integrate log-depth gradients of a pinhole camera; return z = −depth, scale 1."""
    H, W = mask.shape
    n = np.where(mask[..., None], normals, np.array([0.0, 0.0, 1.0])).astype(np.float64)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    # OpenCV camera frame (x right, y down, z forward): n_cv = (n_x, −n_y, −n_z).
    n_cv = n * np.array([1.0, -1.0, -1.0])
    K_inv = np.linalg.inv(intrinsics)
    row, col = np.mgrid[:H, :W].astype(np.float64)
    ray = np.stack([col, row, np.ones_like(col)], axis=-1) @ K_inv.T  # r = K⁻¹(u, v, 1)
    denom = np.einsum("hwk,hwk->hw", n_cv, ray)  # n·r < 0 when the pixel faces the camera
    cos_view = -denom / np.linalg.norm(ray, axis=-1)
    away = mask & (cos_view <= _MIN_NZ)
    if away.any():
        raise InputError(
            f"`normals` has {int(away.sum())} pixels inside `mask` whose normal makes "
            f"cos <= {_MIN_NZ:g} with the viewing ray of `intrinsics` (edge-on or facing "
            f"away; first at (row, col) = {_first_index(away)}). Set them False in `mask`."
        )
    r_col, r_row = K_inv[:, 0], K_inv[:, 1]  # ∂r/∂u and ∂r/∂v
    grad_col = np.where(mask, -(n_cv @ r_col) / denom, 0.0)  # ∂ log d / ∂col
    grad_row = np.where(mask, -(n_cv @ r_row) / denom, 0.0)  # ∂ log d / ∂row
    confidence = np.square(denom)
    # f·Δlog d ≈ Δd / (d/f): the depth step in units of the pixel footprint, so k
    # keeps the meaning it has for the orthographic slopes.
    scale = (1.0 / float(np.linalg.norm(r_col)), 1.0 / float(np.linalg.norm(r_row)))
    log_depth = _run(method, grad_col, grad_row, mask, options, confidence, scale)
    return -np.exp(log_depth)


#: Methods that compute in float32 when given float32 normals or gradients.
_FLOAT32_METHODS = frozenset({"dct", "fft"})


# --------------------------------------------------------------------------- public API


def integrate_gradients(
    p: Any,
    q: Any,
    /,
    *,
    mask: Any = None,
    method: str = "dct",
    spacing: tuple[float, float] = (1.0, 1.0),
    options: Mapping[str, Any] | None = None,
) -> np.ndarray:
    """Integrate a gradient field ``(p, q)`` into a height map.

    Parameters
    ----------
    p : array_like, shape (H, W)
        ``∂z/∂x``, x to the right (increasing column); dimensionless (height unit
        per unit of `spacing`).
    q : array_like, shape (H, W)
        ``∂z/∂y``, y **up** (decreasing row); dimensionless.
    mask : array_like of bool, shape (H, W), optional
        Pixels to integrate; None means all. `p` and `q` must be finite inside it;
        values outside it are ignored (they may be NaN).
    method : {"dct", "fft", "poisson", "bilateral"}
        Solver, see :data:`METHODS` and Notes.
    spacing : tuple of float
        ``(dx, dy)``: column width and row height, in the length unit wanted for
        z. The default ``(1, 1)`` gives z in pixel units.
    options : mapping, optional
        Method options, as in :func:`integrate_normals`.

    Returns
    -------
    z : numpy.ndarray, shape (H, W), float64
        Height toward the camera in the unit of `spacing`; NaN outside `mask`.
        The integration constant is fixed by mean(z) = 0 over the mask — for
        ``"poisson"``, over each 4-connected component of the mask separately.

    Raises
    ------
    InputError
        If `p` and `q` are not 2-D arrays of one shape, `mask` does not match or
        selects nothing, `p` or `q` are not finite inside `mask`, `spacing` is
        not two positive numbers or `method` is not in :data:`METHODS`.

    Notes
    -----
    See :func:`integrate_normals` for the methods, their boundary handling and
    the sign conventions. In array terms ``∂z/∂col = p·dx`` and
    ``∂z/∂row = −q·dy``.

    References
    ----------
    .. [1] R. T. Frankot, R. Chellappa, "A method for enforcing integrability in
       shape from shading algorithms", IEEE TPAMI 10(4), 1988.
       https://doi.org/10.1109/34.3909
    .. [2] T. Simchony, R. Chellappa, M. Shao, "Direct analytical methods for
       solving Poisson equations in computer vision problems", IEEE TPAMI 12(5),
       1990. https://doi.org/10.1109/34.55103
    .. [3] Y. Quéau, J.-D. Durou, J.-F. Aujol, "Normal integration: a survey",
       J. Math. Imaging Vis. 60, 2018. https://doi.org/10.1007/s10851-017-0773-x

    Examples
    --------
    A plane rising by 0.5 per pixel upward (toward row 0):

    >>> import numpy as np
    >>> z = integrate_gradients(np.zeros((4, 2)), np.full((4, 2), 0.5))
    >>> z[:, 0].round(12)
    array([ 0.75,  0.25, -0.25, -0.75])
    """
    check_choice(method, METHODS, "method")
    p_arr = as_float(p, "p")
    q_arr = as_float(q, "q")
    if p_arr.ndim != 2 or p_arr.size == 0 or q_arr.shape != p_arr.shape:
        raise InputError(
            "`p` and `q` must be non-empty 2-D arrays of one shape (H, W); got "
            f"{shape_str(p_arr.shape)} and {shape_str(q_arr.shape)}."
        )
    opts = _check_options(method, options)
    valid = check_mask(mask, p_arr.shape)
    step = _check_spacing(spacing)
    _check_finite_in_mask(p_arr, valid, "p")
    _check_finite_in_mask(q_arr, valid, "q")
    return _integrate(p_arr, q_arr, valid, method, step, opts)


def integrate_normals(
    normals: Any,
    /,
    *,
    mask: Any = None,
    method: str = "dct",
    spacing: tuple[float, float] = (1.0, 1.0),
    options: Mapping[str, Any] | None = None,
    intrinsics: Any = None,
) -> np.ndarray:
    """Integrate a normal map into a height map.

    Parameters
    ----------
    normals : array_like, shape (H, W, 3)
        Surface normals in the camera frame: x right (increasing column), y up
        (decreasing row), z toward the camera. Only the direction is used
        (``p = −n_x/n_z``, ``q = −n_y/n_z``), so unit length is not required.
        Values outside `mask` are ignored (they may be NaN).
    mask : array_like of bool, shape (H, W), optional
        Pixels to integrate; None means all.
    method : {"dct", "fft", "poisson", "bilateral"}
        Solver, see :data:`METHODS` and Notes.
    spacing : tuple of float
        ``(dx, dy)``: column width and row height, in the length unit wanted for
        z. The default ``(1, 1)`` gives z in pixel units (the DESIGN contract).
    options : mapping, optional
        Method options; only ``"bilateral"`` has any: ``k`` (sharpness of the
        discontinuity weights, 2.0), ``max_iter`` (150), ``tol`` (1e-4).
        Options for a method that takes none raise.
    intrinsics : array_like, shape (3, 3), optional
        Pinhole camera matrix for normals seen by a perspective camera: the
        log-depth is integrated and ``z = −depth`` is returned, scaled so the
        geometric-mean depth of each component is 1 (multiply by a known
        distance for mm). Requires ``spacing = (1, 1)``.

    Returns
    -------
    z : numpy.ndarray, shape (H, W), float64
        Height toward the camera in the unit of `spacing`; NaN outside `mask`.
        The integration constant is fixed by mean(z) = 0 over the mask — for
        ``"poisson"``, over each 4-connected component separately, since the
        offset between components is not observable from normals.

    Raises
    ------
    InputError
        If `normals` is not ``(H, W, 3)``; `mask` does not match or selects
        nothing; a pixel inside `mask` has a NaN/infinite component or
        ``n_z <= 1e-3`` (edge-on or facing away; the message says how many —
        exclude them through `mask`, they are never filled silently); `spacing`
        is not two positive numbers; `method` is not in :data:`METHODS`.

    Notes
    -----
    All methods are least-squares fits of z to the gradients; they differ in the
    domain and boundary condition (equations in
    ``docs/methods/normal_integration.md``):

    - ``"fft"`` implements Frankot & Chellappa [1]_: the surface is assumed
      periodic over the rectangle, ``Z = −j(ω_c G_c + ω_r G_r)/(ω_c² + ω_r²)``
      with the forward DFT kernel ``e^{−jωn}`` of numpy/scipy. The seed paper's
      Eq. 29 writes ``+j``; with this DFT convention that yields −z (it is right
      only for the opposite transform sign), so lumiform uses ``−j`` as in [1]_.
      A non-periodic surface is warped near all four borders, and the mean slope
      (the DC term of the gradients) is lost: a plane integrates to 0.
    - ``"dct"`` implements Simchony, Chellappa & Shao [2]_: the discrete Poisson
      equation with Neumann boundary on the whole rectangle, solved exactly in
      the DCT-II basis. The divergence is built from the same edge equations as
      the Laplacian, so a plane (any surface whose edge-averaged gradients are
      exact differences) integrates exactly.
    - ``"poisson"`` implements the masked least squares of Quéau et al. [3]_:
      only edges between two mask pixels enter, so the background cannot bend
      the part. Each 4-connected component is integrated independently.

    With a mask, ``"fft"`` and ``"dct"`` still integrate the whole rectangle with
    the gradients outside the mask set to 0 and return NaN outside: the flat
    background pulls the part toward it near the mask edge (a tilted plane on a
    disc comes out bent). Float32 normals are integrated in float32 by ``"dct"``
    and ``"fft"`` (speed; the result is still returned as float64): on a
    1296×966 plane spanning 581 px of height the float32 ``"dct"`` differs from
    float64 by at most 9e-5 px (1e-4 px on a 131 px paraboloid).

    Use ``"poisson"`` whenever the mask is not the whole
    image; ``"dct"`` is the fastest exact choice for full rectangles, ``"fft"``
    only for periodic surfaces.

    References
    ----------
    .. [1] R. T. Frankot, R. Chellappa, "A method for enforcing integrability in
       shape from shading algorithms", IEEE TPAMI 10(4), 1988.
       https://doi.org/10.1109/34.3909
    .. [2] T. Simchony, R. Chellappa, M. Shao, "Direct analytical methods for
       solving Poisson equations in computer vision problems", IEEE TPAMI 12(5),
       1990. https://doi.org/10.1109/34.55103
    .. [3] Y. Quéau, J.-D. Durou, J.-F. Aujol, "Normal integration: a survey",
       J. Math. Imaging Vis. 60, 2018. https://doi.org/10.1007/s10851-017-0773-x

    Examples
    --------
    Sign conventions on two planes. The plane z = 0.5·x rises to the right; its
    normal leans the other way, (−0.5, 0, 1)/‖·‖, so p = 0.5 and z grows with the
    column index:

    >>> import numpy as np
    >>> n = np.empty((4, 4, 3))
    >>> n[...] = np.array([-0.5, 0.0, 1.0]) / np.hypot(0.5, 1.0)
    >>> z = integrate_normals(n)
    >>> z[0].round(12)
    array([-0.75, -0.25,  0.25,  0.75])

    The plane z = 0.5·y rises upward (y up), normal (0, −0.5, 1)/‖·‖: z grows
    toward row 0, and the spacing scales it to millimetres:

    >>> n[...] = np.array([0.0, -0.5, 1.0]) / np.hypot(0.5, 1.0)
    >>> integrate_normals(n, method="poisson", spacing=(0.1, 0.1))[:, 0].round(12)
    array([ 0.075,  0.025, -0.025, -0.075])
    """
    check_choice(method, METHODS, "method")
    arr = as_float(normals, "normals")
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InputError(f"`normals` must have shape (H, W, 3); got {shape_str(arr.shape)}.")
    opts = _check_options(method, options)
    valid = check_mask(mask, arr.shape[:2])
    step = _check_spacing(spacing)
    K = None
    if intrinsics is not None:
        K = _check_intrinsics(intrinsics)
        if step != (1.0, 1.0):
            raise InputError(
                f"`spacing` does not apply with `intrinsics` (got {spacing!r}): a perspective "
                "pixel's footprint grows with depth, and the result is the depth up to one "
                "scale factor. Leave `spacing` at (1, 1) and scale the result instead."
            )
    full = bool(valid.all())
    bad = valid & ~np.isfinite(arr).all(axis=2) if not (full and np.isfinite(arr).all()) else None
    if bad is not None and bad.any():
        raise InputError(
            f"`normals` has {int(bad.sum())} pixels inside `mask` with NaN or infinite "
            f"components (first at (row, col) = {_first_index(bad)}). Set them False in "
            "`mask` (e.g. `mask & np.isfinite(normals).all(axis=-1)`); they are not filled."
        )
    if K is not None:
        return _integrate_perspective(arr, valid, method, K, opts)
    n_z = arr[..., 2] if full else np.where(valid, arr[..., 2], 1.0)
    flat = n_z <= _MIN_NZ
    if flat.any():
        raise InputError(
            f"`normals` has {int(flat.sum())} pixels inside `mask` with n_z <= {_MIN_NZ:g} "
            f"(edge-on or facing away from the camera; first at (row, col) = "
            f"{_first_index(flat)}). Integration needs n_z > 0: set them False in `mask`."
        )
    if full:
        inv_nz = np.divide(-1.0, n_z, dtype=arr.dtype)
        grad_x = arr[..., 0] * inv_nz
        grad_y = arr[..., 1] * inv_nz
    else:
        grad_x = -np.where(valid, arr[..., 0], 0.0) / n_z
        grad_y = -np.where(valid, arr[..., 1], 0.0) / n_z
    return _integrate(grad_x, grad_y, valid, method, step, opts)
