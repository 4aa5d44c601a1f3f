"""KCS-like container-ship hull form (pure numpy, no Capytaine).

The hull is a mathematical form tuned to the KCS particulars used by the
paper (Lpp 230 m, B 32 m, T 10.8 m, displacement 52030 m^3, CB 0.65 on Lpp,
Cm ~0.985, LCB -3.404 m from midship). It is *not* the real KCS offsets
table; it reproduces the features that matter for the linear seakeeping
response: a box-like midship section, a parallel middle body, a fine
entrance, a full aft waterplane ending in a wide, slightly immersed transom,
a rising aft buttock and a deep (bulb-like) forefoot.

Body frame (all lengths in metres): origin at the waterline, on the
centreline, at midship (Lpp/2); x forward, y to port, z up. The wetted hull
occupies ``x_transom <= x <= x_transom + lwl``, ``z <= 0``.

Hull definition
---------------
At each station x the half-breadth of the section is

    y(x, zeta) = b(x) * (1 - zeta ** n(x)),   z = -zeta * d(x),  0 <= zeta <= 1,

where ``b(x)`` is the waterline half-breadth, ``d(x)`` the local keel depth
and ``n(x)`` a section-fullness exponent. The section area is therefore
``A(x) = 2 b d n / (n + 1)`` and the section coefficient ``n / (n + 1)``.

* ``b``: constant ``B/2`` over the parallel middle body
  ``[x_pmb_aft, x_pmb_fwd]``; forward ``b = B/2 (1 - t**bow_exponent)``
  (zero at the stem); aft ``b = B/2 (1 - (1 - w_tr) t**stern_exponent)``
  where ``w_tr`` is the transom half-breadth ratio.
* ``d``: ``T`` forward of ``x_keel_rise``; aft of it the keel rises as
  ``d = T - (T - d_tr) t**keel_rise_exponent`` to the transom immersion
  ``d_tr``. Forward the keel stays at ``T`` up to the stem (forefoot / bulb).
* ``n``: ``n_mid = Cm / (1 - Cm)`` over the parallel middle body, blending
  geometrically to ``n_bow`` / ``n_stern`` at the ends.

The mesh is made of quadrilateral panels (a few collapse to triangles at the
transom keel corner, encoded as quads with a repeated vertex index). Face
normals point out of the hull, into the water.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

__all__ = [
    "KCSHullParticulars",
    "DEFAULT_KCS",
    "waterline_half_breadth",
    "local_draft",
    "section_exponent",
    "half_breadth",
    "sectional_area",
    "displacement",
    "centre_of_buoyancy",
    "waterplane_properties",
    "form_coefficients",
    "hull_panels",
    "panel_mesh_volume",
    "panel_mesh_area",
]


@dataclass(frozen=True)
class KCSHullParticulars:
    """Particulars and form parameters of the KCS-like hull.

    Attributes
    ----------
    lpp : float
        Length between perpendiculars [m] (AP at -lpp/2, FP at +lpp/2).
    lwl : float
        Length of the design waterline [m], from transom to stem.
    beam : float
        Moulded breadth B [m].
    depth : float
        Moulded depth D [m] (informative only; the mesh stops at z = 0).
    draft : float
        Design draft T [m].
    x_transom : float
        x of the transom / aft end of the waterline [m] (fwd +).
        The stem is at ``x_transom + lwl``.
    transom_halfbeam_ratio : float
        Waterline half-breadth at the transom divided by B/2 [-].
    transom_immersion : float
        Keel depth below the waterline at the transom [m].
    x_pmb_aft, x_pmb_fwd : float
        Aft and forward ends of the parallel middle body [m].
    bow_exponent : float
        Exponent of the forward waterline ``1 - t**p`` [-].
    stern_exponent : float
        Exponent of the aft waterline taper [-].
    x_keel_rise : float
        x at which the keel starts to rise towards the transom [m].
    keel_rise_exponent : float
        Exponent of the keel-rise curve [-].
    midship_coefficient : float
        Target midship-section coefficient Cm [-].
    n_bow, n_stern : float
        Section-fullness exponents at the stem and at the transom [-].
    section_blend_exponent : float
        Exponent of the blend of ``log n`` from midship to the ends [-].
    """

    lpp: float = 230.0
    lwl: float = 232.5
    beam: float = 32.0
    depth: float = 19.0
    draft: float = 10.8
    x_transom: float = -117.5
    transom_halfbeam_ratio: float = 0.8
    transom_immersion: float = 1.0
    x_pmb_aft: float = -35.46
    x_pmb_fwd: float = -5.46
    bow_exponent: float = 2.3
    stern_exponent: float = 5.41
    x_keel_rise: float = -20.31
    keel_rise_exponent: float = 1.6
    midship_coefficient: float = 0.985
    n_bow: float = 1.5
    n_stern: float = 2.15
    section_blend_exponent: float = 1.0

    @property
    def x_stem(self) -> float:
        """x of the stem at the waterline [m]."""
        return self.x_transom + self.lwl

    @property
    def n_mid(self) -> float:
        """Midship section-fullness exponent ``Cm / (1 - Cm)`` [-]."""
        return self.midship_coefficient / (1.0 - self.midship_coefficient)


#: Default hull, tuned to the paper's KCS particulars.
DEFAULT_KCS = KCSHullParticulars()


def _fwd_param(p: KCSHullParticulars, x: np.ndarray) -> np.ndarray:
    """Normalised distance into the forebody, 0 at x_pmb_fwd, 1 at the stem."""
    return np.clip((x - p.x_pmb_fwd) / (p.x_stem - p.x_pmb_fwd), 0.0, 1.0)


def _aft_param(p: KCSHullParticulars, x: np.ndarray) -> np.ndarray:
    """Normalised distance into the aftbody, 0 at x_pmb_aft, 1 at the transom."""
    return np.clip((p.x_pmb_aft - x) / (p.x_pmb_aft - p.x_transom), 0.0, 1.0)


def waterline_half_breadth(p: KCSHullParticulars, x: np.ndarray) -> np.ndarray:
    """Waterline half-breadth b(x) [m].

    Parameters
    ----------
    p : KCSHullParticulars
        Hull definition.
    x : array_like
        Longitudinal positions [m] (fwd +, from midship).

    Returns
    -------
    numpy.ndarray
        Half-breadth at z = 0 [m]; zero outside the waterline length.
    """
    x = np.asarray(x, dtype=float)
    half = 0.5 * p.beam
    tf = _fwd_param(p, x)
    ta = _aft_param(p, x)
    b = np.full_like(x, half)
    b = np.where(x > p.x_pmb_fwd, half * (1.0 - tf**p.bow_exponent), b)
    b = np.where(
        x < p.x_pmb_aft,
        half * (1.0 - (1.0 - p.transom_halfbeam_ratio) * ta**p.stern_exponent),
        b,
    )
    inside = (x >= p.x_transom - 1e-9) & (x <= p.x_stem + 1e-9)
    return np.where(inside, np.maximum(b, 0.0), 0.0)


def local_draft(p: KCSHullParticulars, x: np.ndarray) -> np.ndarray:
    """Local keel depth d(x) below the waterline [m] (positive)."""
    x = np.asarray(x, dtype=float)
    t = np.clip((p.x_keel_rise - x) / (p.x_keel_rise - p.x_transom), 0.0, 1.0)
    return p.draft - (p.draft - p.transom_immersion) * t**p.keel_rise_exponent


def section_exponent(p: KCSHullParticulars, x: np.ndarray) -> np.ndarray:
    """Section-fullness exponent n(x) [-] (section coefficient n/(n+1))."""
    x = np.asarray(x, dtype=float)
    s = p.section_blend_exponent
    tf = _fwd_param(p, x) ** s
    ta = _aft_param(p, x) ** s
    ln_mid = np.log(p.n_mid)
    ln = ln_mid + tf * (np.log(p.n_bow) - ln_mid) + ta * (np.log(p.n_stern) - ln_mid)
    return np.exp(ln)


def half_breadth(p: KCSHullParticulars, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Hull half-breadth y(x, z) [m] for z <= 0 (zero below the keel)."""
    x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
    d = local_draft(p, x)
    zeta = np.clip(-z / d, 0.0, 1.0)
    y = waterline_half_breadth(p, x) * (1.0 - zeta ** section_exponent(p, x))
    return np.where((z <= 0.0) & (-z <= d), y, 0.0)


def sectional_area(p: KCSHullParticulars, x: np.ndarray) -> np.ndarray:
    """Immersed section area A(x) = 2 b d n / (n + 1) [m^2]."""
    n = section_exponent(p, x)
    return 2.0 * waterline_half_breadth(p, x) * local_draft(p, x) * n / (n + 1.0)


def _x_grid(p: KCSHullParticulars, n: int = 20001) -> np.ndarray:
    return np.linspace(p.x_transom, p.x_stem, n)


def displacement(p: KCSHullParticulars = DEFAULT_KCS) -> float:
    """Displaced volume [m^3] (integral of the sectional-area curve)."""
    x = _x_grid(p)
    return float(np.trapezoid(sectional_area(p, x), x))


def centre_of_buoyancy(p: KCSHullParticulars = DEFAULT_KCS) -> Tuple[float, float]:
    """Centre of buoyancy (LCB, VCB) [m].

    Returns
    -------
    tuple of float
        ``(x_B, z_B)``: x from midship (fwd +) and z from the waterline
        (negative, below it).
    """
    x = _x_grid(p)
    a = sectional_area(p, x)
    v = np.trapezoid(a, x)
    b = waterline_half_breadth(p, x)
    d = local_draft(p, x)
    n = section_exponent(p, x)
    # first moment of the section about z = 0: int z * 2y dz
    mz = -2.0 * b * d**2 * (0.5 - 1.0 / (n + 2.0))
    return float(np.trapezoid(a * x, x) / v), float(np.trapezoid(mz, x) / v)


def waterplane_properties(p: KCSHullParticulars = DEFAULT_KCS) -> dict:
    """Waterplane area and moments.

    Returns
    -------
    dict
        ``area`` [m^2], ``x_f`` centre of flotation [m], ``i_t`` transverse
        second moment about the centreline [m^4], ``i_l`` longitudinal
        second moment about x = 0 [m^4], ``cwp`` waterplane coefficient on
        LWL x B [-].
    """
    x = _x_grid(p)
    b = waterline_half_breadth(p, x)
    area = np.trapezoid(2.0 * b, x)
    return {
        "area": float(area),
        "x_f": float(np.trapezoid(2.0 * b * x, x) / area),
        "i_t": float(np.trapezoid(2.0 / 3.0 * b**3, x)),
        "i_l": float(np.trapezoid(2.0 * b * x**2, x)),
        "cwp": float(area / (p.lwl * p.beam)),
    }


def form_coefficients(p: KCSHullParticulars = DEFAULT_KCS) -> dict:
    """Form coefficients [-].

    Returns
    -------
    dict
        ``cb`` (on Lpp), ``cb_lwl`` (on LWL), ``cm`` (section at x = 0),
        ``cp`` (prismatic on Lpp), ``cwp`` (on LWL).
    """
    v = displacement(p)
    cm = float(sectional_area(p, np.array([0.0]))[0] / (p.beam * p.draft))
    cb = v / (p.lpp * p.beam * p.draft)
    return {
        "cb": cb,
        "cb_lwl": v / (p.lwl * p.beam * p.draft),
        "cm": cm,
        "cp": cb / cm,
        "cwp": waterplane_properties(p)["cwp"],
    }


def _section_nodes(b: float, d: float, n: float, m: int, stretch: float) -> np.ndarray:
    """Points along one half-section, equally spaced in (stretched) arc length.

    Returns an array (m + 1, 2) of (y, z) from the waterline (j = 0) to the
    keel on the centreline (j = m).
    """
    zeta_a = np.linspace(0.0, 1.0, 801)
    if b > 0.0:
        # sample the (nearly flat) bottom by y as well, for large n
        yb = np.linspace(0.0, b, 801)
        zeta_b = (1.0 - yb / b) ** (1.0 / n)
        zeta = np.unique(np.concatenate([zeta_a, zeta_b]))
    else:
        zeta = zeta_a
    y = b * (1.0 - zeta**n)
    z = -zeta * d
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(y), np.diff(z)))])
    u = np.linspace(0.0, 1.0, m + 1)
    # cluster nodes towards the free surface (stretch > 1) with a power law
    # blended with the uniform distribution, keep the keel end moderate.
    u = 0.5 * (u + u**stretch)
    target = u * s[-1]
    return np.column_stack([np.interp(target, s, y), np.interp(target, s, z)])


def hull_panels(
    p: KCSHullParticulars = DEFAULT_KCS,
    n_x: int = 64,
    n_girth: int = 12,
    n_transom: int = 4,
    half: bool = False,
    x_cluster: float = 0.5,
    girth_stretch: float = 1.5,
) -> Tuple[np.ndarray, np.ndarray]:
    """Quadrilateral panel mesh of the wetted hull (z <= 0), without lid.

    Parameters
    ----------
    p : KCSHullParticulars
        Hull definition.
    n_x : int
        Number of panels along the hull (per row).
    n_girth : int
        Number of panels along the half-girth of each section.
    n_transom : int
        Number of panel columns across each half of the transom.
    half : bool
        If True return only the port half (y >= 0), e.g. for a
        reflection-symmetric BEM mesh; otherwise the full hull.
    x_cluster : float
        Fraction (0..1) of cosine clustering of the stations towards both
        ends (0: uniform spacing, 1: pure cosine).
    girth_stretch : float
        >= 1; clusters girth nodes towards the waterline.

    Returns
    -------
    vertices : numpy.ndarray, shape (n_vertices, 3)
        Vertex coordinates [m] in the body frame.
    faces : numpy.ndarray of int, shape (n_faces, 4)
        Vertex indices of each panel, ordered so that the normal
        (right-hand rule) points into the water. Triangles repeat a vertex.
    """
    s = np.linspace(0.0, 1.0, n_x + 1)
    s = (1.0 - x_cluster) * s + x_cluster * 0.5 * (1.0 - np.cos(np.pi * s))
    xs = p.x_transom + s * p.lwl
    bs = waterline_half_breadth(p, xs)
    ds = local_draft(p, xs)
    ns = section_exponent(p, xs)

    grid = np.empty((n_x + 1, n_girth + 1, 3))
    for i, x in enumerate(xs):
        yz = _section_nodes(float(bs[i]), float(ds[i]), float(ns[i]), n_girth, girth_stretch)
        grid[i, :, 0] = x
        grid[i, :, 1] = yz[:, 0]
        grid[i, :, 2] = yz[:, 1]

    verts = [grid.reshape(-1, 3)]
    idx = np.arange((n_x + 1) * (n_girth + 1)).reshape(n_x + 1, n_girth + 1)
    # port side: (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1) gives normal +y
    faces = [
        np.stack(
            [idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1
        ).reshape(-1, 4)
    ]

    # transom: flat face at x = x_transom, strips between consecutive
    # section nodes, split in n_transom columns towards the centreline.
    sec = grid[0]
    frac = np.linspace(1.0, 0.0, n_transom + 1)  # from the side to the centreline
    tv = np.empty((n_girth + 1, n_transom + 1, 3))
    tv[:, :, 0] = p.x_transom
    tv[:, :, 1] = sec[:, 1:2] * frac[None, :]
    tv[:, :, 2] = sec[:, 2:3]
    offset = idx.size
    tidx = offset + np.arange(tv.shape[0] * tv.shape[1]).reshape(tv.shape[:2])
    verts.append(tv.reshape(-1, 3))
    # normal must point to -x: (j, k) -> (j+1, k) -> (j+1, k+1) -> (j, k+1)
    # with j downwards (-z) and k towards the centreline (-y): (-z) x (-y) = -x
    faces.append(
        np.stack(
            [tidx[:-1, :-1], tidx[1:, :-1], tidx[1:, 1:], tidx[:-1, 1:]], axis=-1
        ).reshape(-1, 4)
    )

    vertices = np.concatenate(verts)
    faces_arr = np.concatenate(faces)
    if not half:
        mirrored = vertices * np.array([1.0, -1.0, 1.0])
        vertices = np.concatenate([vertices, mirrored])
        faces_arr = np.concatenate([faces_arr, faces_arr[:, ::-1] + len(mirrored)])
    return _merge_vertices(vertices, faces_arr)


def _merge_vertices(
    vertices: np.ndarray, faces: np.ndarray, decimals: int = 6
) -> Tuple[np.ndarray, np.ndarray]:
    """Merge coincident vertices, collapse repeated indices, drop null panels."""
    key = np.round(vertices, decimals) + 0.0  # +0.0 turns -0.0 into 0.0
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    out = []
    for face in f:
        u = list(dict.fromkeys(face.tolist()))
        if len(u) == 4:
            out.append(u)
        elif len(u) == 3:
            out.append(u + [u[2]])
    faces_out = np.array(out, dtype=int)
    used = np.unique(faces_out)
    remap = -np.ones(len(uniq), dtype=int)
    remap[used] = np.arange(len(used))
    return uniq[used], remap[faces_out]


def _face_vectors(vertices: np.ndarray, faces: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Area-weighted normal vectors and centroids of the panels."""
    v = vertices[faces]  # (nf, 4, 3)
    # quad area vector = 0.5 * (d1 x d2) with the diagonals (exact for planar
    # quads, also for the degenerate ones)
    nvec = 0.5 * np.cross(v[:, 2] - v[:, 0], v[:, 3] - v[:, 1])
    return nvec, v.mean(axis=1)


def panel_mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Displaced volume of an open (z <= 0) hull mesh [m^3].

    Uses the divergence theorem, ``V = integral of z n_z dS``; the missing
    waterplane (z = 0) contributes nothing. Normals must point into the water.
    """
    nvec, c = _face_vectors(vertices, faces)
    return float(np.sum(c[:, 2] * nvec[:, 2]))


def panel_mesh_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Wetted surface area of the panel mesh [m^2]."""
    nvec, _ = _face_vectors(vertices, faces)
    return float(np.sum(np.linalg.norm(nvec, axis=1)))
