"""Compute the KCS heave/roll/pitch RAO table with Capytaine (BEM).

Run from the repository root::

    python -m ahc_env.vessel.hydro.compute_kcs_rao --out ahc_env/vessel/data/kcs_rao.csv

Model
-----
* Hull: :mod:`ahc_env.vessel.hydro.kcs_hull` (KCS-like analytic form,
  reflection-symmetric panel mesh about y = 0) plus an interior lid on the
  waterplane (``mesh.generate_lid()``) to remove irregular frequencies.
* Infinite water depth, zero forward speed, rho = 1025 kg/m^3, g = 9.81 m/s^2.
* Full 6-DOF rigid body, all dofs free, rotation centre at the body origin
  (waterline, centreline, midship). Surge, sway and yaw have no hydrostatic
  restoring; they are kept because sway and yaw couple with roll (and surge
  with pitch) through the added mass / damping and the inertia (the CG is
  3.551 m above the origin). Dropping them would over-restrain roll.
* Mass ``m = rho * V_mesh`` (equilibrium with the mesh displacement),
  CG at ``(LCB_mesh, 0, +3.551)`` m (VCG 14.351 m above keel; LCG = LCB so
  the ship floats at even keel). Radii of gyration about the CG:
  kxx = 12.88 m, kyy = 57.5 m, kzz = kyy (not given by the paper; yaw only
  enters through weak coupling). The 6x6 rigid-body mass matrix is
  transferred to the origin exactly.
* Hydrostatic stiffness: Capytaine's ``compute_hydrostatic_stiffness`` about
  the origin, then ``C44`` is overridden by ``rho g V GM`` with GM = 0.6 m
  (the analytic hull does not have the real KCS KM; the paper's GM is
  imposed). The terms ``C46`` and ``C56`` (zero for LCG = LCB) are zeroed.
* In head and following seas (heading 0 / 180 deg) sway, roll and yaw are
  set to exactly zero (port/starboard symmetry; the BEM leaves a ~1e-5 rad/m
  numerical residue).
* Viscous roll damping: a linear roll damping ``B44_visc = 2 zeta
  sqrt(C44 (I44_G + A44_G(omega_n)))`` is added, ``zeta`` = roll damping ratio
  (fraction of critical, default 0.05), ``omega_n`` the undamped roll natural
  frequency found from the BEM added inertia about the CG axis. A pure
  moment is reference-point independent, so it enters only the (4, 4) term.

Conventions of the output (same as the MDLHydroD reference table)
-----------------------------------------------------------------
* Heading ``heading_deg`` = direction of wave *propagation* measured from the
  ship's +x (forward) axis towards +y (port): 180 = head seas, 90 = waves
  travelling towards port (beam seas), 0 = following seas. This is
  numerically the same angle as Capytaine's ``wave_direction`` (in radians):
  ``heading_deg = degrees(wave_direction)``. 225 deg (not written) is the
  mirror of 135 deg with roll negated.
* Phase: time factor ``exp(+i omega t)``, i.e. a response is
  ``Re{X exp(i omega t)}`` for a wave crest of unit amplitude at the origin
  at t = 0. Capytaine uses ``exp(-i omega t)``, so ``X_out = conj(X_capytaine)``.
  At low frequency: heave -> 1, pitch -> +i k cos(heading), roll ->
  -i k sin(heading).
* DOFs: heave (+z up) of the body origin [m/m]; roll and pitch are
  right-handed rotations about +x and +y [rad/m], so that the vertical
  displacement of a point (x, y) is ``eta3 + y eta4 - x eta5``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from ahc_env.vessel.hydro.kcs_hull import (
    DEFAULT_KCS,
    KCSHullParticulars,
    hull_panels,
)
from ahc_env.vessel.rao import RaoTable, write_rao_csv

RHO: float = 1025.0
G: float = 9.81
VCG_ABOVE_WL: float = 3.551  # m (KG = 14.351 m, T = 10.8 m)
GM: float = 0.6  # m
KXX: float = 12.88  # m, about CG
KYY: float = 57.5  # m, about CG
KZZ: float = 57.5  # m, about CG (assumed = kyy)
DEFAULT_ROLL_DAMPING_RATIO: float = 0.05
DOF_NAMES: Tuple[str, ...] = ("Surge", "Sway", "Heave", "Roll", "Pitch", "Yaw")
HEADINGS_DEG: np.ndarray = np.arange(0.0, 180.0 + 1e-9, 15.0)
#: Mesh resolutions selectable with ``--panels``: (n_x, n_girth, n_transom).
MESH_PRESETS: Dict[str, Tuple[int, int, int]] = {
    "coarse": (24, 5, 2),
    "medium": (64, 12, 4),
    "fine": (90, 16, 5),
}


def _skew(r: np.ndarray) -> np.ndarray:
    """Matrix S(r) with S(r) @ v = r x v."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def rigid_body_mass_matrix(
    mass: float, cog: np.ndarray, radii: Tuple[float, float, float]
) -> np.ndarray:
    """6x6 rigid-body mass matrix about the origin.

    Parameters
    ----------
    mass : float
        Mass [kg].
    cog : array_like, shape (3,)
        Centre of gravity in the body frame [m].
    radii : tuple of float
        Radii of gyration (kxx, kyy, kzz) about the CG [m] (principal axes
        parallel to the body axes).

    Returns
    -------
    numpy.ndarray, shape (6, 6)
        Mass matrix for (surge, sway, heave, roll, pitch, yaw) with the
        rotations about the origin [kg, kg m, kg m^2].
    """
    r = np.asarray(cog, dtype=float)
    s = _skew(r)
    i_g = mass * np.diag(np.asarray(radii, dtype=float) ** 2)
    i_o = i_g + mass * (r @ r * np.eye(3) - np.outer(r, r))
    m = np.zeros((6, 6))
    m[:3, :3] = mass * np.eye(3)
    m[:3, 3:] = -mass * s
    m[3:, :3] = mass * s
    m[3:, 3:] = i_o
    return m


def build_body(
    hull: KCSHullParticulars = DEFAULT_KCS,
    mesh_resolution: Tuple[int, int, int] = MESH_PRESETS["medium"],
    lid: bool = True,
):
    """Capytaine FloatingBody of the KCS-like hull (6 rigid dofs about the origin).

    Returns
    -------
    body : capytaine.FloatingBody
    info : dict
        ``n_panels_hull``, ``n_panels_lid`` (full-ship counts), ``volume``
        [m^3], ``lcb`` [m], ``mass`` [kg], ``cog`` [m].
    """
    import capytaine as cpt

    n_x, n_girth, n_transom = mesh_resolution
    verts, faces = hull_panels(hull, n_x=n_x, n_girth=n_girth, n_transom=n_transom, half=True)
    half = cpt.Mesh(verts, faces, name="kcs_half")
    mesh = cpt.ReflectionSymmetricMesh(half, plane="xOz", name="kcs_hull")
    lid_mesh = mesh.generate_lid(z=0.0) if lid else None

    probe = cpt.FloatingBody(mesh=mesh, dofs=cpt.rigid_body_dofs(rotation_center=(0.0, 0.0, 0.0)))
    volume = float(probe.disp_volume)
    lcb = float(probe.center_of_buoyancy[0])
    mass = RHO * volume
    cog = np.array([lcb, 0.0, VCG_ABOVE_WL])
    body = cpt.FloatingBody(
        mesh=mesh,
        dofs=cpt.rigid_body_dofs(rotation_center=(0.0, 0.0, 0.0)),
        lid_mesh=lid_mesh,
        center_of_mass=cog,
        mass=mass,
        name="kcs",
    )
    info = {
        "n_panels_hull": int(mesh.nb_faces),
        "n_panels_lid": int(lid_mesh.nb_faces) if lid_mesh is not None else 0,
        "volume": volume,
        "lcb": lcb,
        "mass": mass,
        "cog": cog,
    }
    return body, info


def hydrostatic_stiffness(body, volume: float, gm: float = GM) -> np.ndarray:
    """6x6 hydrostatic stiffness about the origin with C44 = rho g V GM [N/m, N, N m]."""
    c = np.asarray(body.compute_hydrostatic_stiffness(rho=RHO, g=G).values, dtype=float)
    c = 0.5 * (c + c.T)
    c[3, 3] = RHO * G * volume * gm
    for i, j in [(3, 5), (4, 5), (2, 3), (3, 4)]:  # zero by symmetry / LCG = LCB
        c[i, j] = c[j, i] = 0.0
    c[:2, :] = c[:, :2] = 0.0
    c[5, :] = c[:, 5] = 0.0
    return c


def _added_roll_inertia_about_cg(a: np.ndarray, zg: float) -> np.ndarray:
    """A44 about a longitudinal axis through (0, 0, zg) from origin-based A (..., 6, 6)."""
    # rotation about G: velocity of point p = w x (p - G) = w x p - w x G;
    # roll w about x through G = roll about origin + sway of -(w x G)_y = +zg*w ... :
    # (w e_x) x (0,0,zg) = (0, -zg w, 0) -> sway = +zg * w.
    t = np.zeros(6)
    t[1] = zg
    t[3] = 1.0
    return np.einsum("i,...ij,j->...", t, a, t)


def solve(
    hull: KCSHullParticulars = DEFAULT_KCS,
    omegas: Optional[Sequence[float]] = None,
    headings_deg: Sequence[float] = HEADINGS_DEG,
    roll_damping_ratio: float = DEFAULT_ROLL_DAMPING_RATIO,
    mesh_resolution: Tuple[int, int, int] = MESH_PRESETS["medium"],
    lid: bool = True,
    n_threads: Optional[int] = None,
) -> dict:
    """Run the BEM and return RAOs in the output (reference) convention.

    Parameters
    ----------
    hull : KCSHullParticulars
        Hull form.
    omegas : sequence of float, optional
        Wave frequencies [rad/s]; default ``np.linspace(0.03, 1.5, 50)``.
    headings_deg : sequence of float
        Headings [deg] (propagation direction from +x; 180 = head seas).
    roll_damping_ratio : float
        Additional linear (viscous) roll damping as a fraction of critical.
    mesh_resolution : tuple of int
        ``(n_x, n_girth, n_transom)`` for :func:`kcs_hull.hull_panels`.
    lid : bool
        Use an interior waterplane lid (irregular-frequency removal).
    n_threads : int, optional
        Threads for the BEM (default: Capytaine's choice).

    Returns
    -------
    dict
        ``omega`` (n_w,), ``heading_deg`` (n_h,), ``rao`` complex
        (n_h, n_w, 6) in the exp(+i omega t) convention, plus ``info``.
    """
    import capytaine as cpt
    import xarray as xr

    if omegas is None:
        omegas = np.linspace(0.03, 1.5, 50)
    omegas = np.asarray(omegas, dtype=float)
    headings_deg = np.asarray(headings_deg, dtype=float)

    t0 = time.perf_counter()
    body, info = build_body(hull, mesh_resolution, lid)
    test_matrix = xr.Dataset(
        coords={
            "omega": omegas,
            "wave_direction": np.radians(headings_deg),
            "radiating_dof": list(body.dofs),
            "water_depth": [np.inf],
            "rho": [RHO],
            "g": [G],
        }
    )
    solver = cpt.BEMSolver()
    kwargs = {} if n_threads is None else {"n_threads": n_threads}
    ds = solver.fill_dataset(
        test_matrix, body, progress_bar=False, _check_wavelength=False, **kwargs
    )
    t_bem = time.perf_counter() - t0

    dofs = list(DOF_NAMES)
    a = ds["added_mass"].sel(radiating_dof=dofs, influenced_dof=dofs).squeeze().values
    b = ds["radiation_damping"].sel(radiating_dof=dofs, influenced_dof=dofs).squeeze().values
    f = (
        ds["excitation_force"]
        .sel(influenced_dof=dofs)
        .squeeze()
        .transpose("wave_direction", "omega", "influenced_dof")
        .values
    )
    a = a.reshape(len(omegas), 6, 6)
    b = b.reshape(len(omegas), 6, 6)
    f = f.reshape(len(headings_deg), len(omegas), 6)

    m = rigid_body_mass_matrix(info["mass"], info["cog"], (KXX, KYY, KZZ))
    c = hydrostatic_stiffness(body, info["volume"])

    # roll natural frequency (uncoupled, about the CG axis) and viscous damping
    zg = info["cog"][2]
    i44g = info["mass"] * KXX**2
    a44g = _added_roll_inertia_about_cg(a, zg)
    wn = np.sqrt(c[3, 3] / (i44g + a44g))
    # fixed point omega = wn(omega) on the frequency grid
    k = int(np.argmin(np.abs(wn - omegas)))
    omega_n = float(np.sqrt(c[3, 3] / (i44g + np.interp(wn[k], omegas, a44g))))
    a44_n = float(np.interp(omega_n, omegas, a44g))
    b44_crit = 2.0 * np.sqrt(c[3, 3] * (i44g + a44_n))
    b_visc = np.zeros((6, 6))
    b_visc[3, 3] = roll_damping_ratio * b44_crit

    rao = np.empty((len(headings_deg), len(omegas), 6), dtype=complex)
    for iw, w in enumerate(omegas):
        h = -(w**2) * (m + a[iw]) - 1j * w * (b[iw] + b_visc) + c
        rao[:, iw, :] = np.linalg.solve(h[None, :, :], f[:, iw, :, None])[..., 0]
    rao = np.conj(rao)  # capytaine exp(-i w t) -> exp(+i w t)
    # head/following seas: sway, roll and yaw vanish exactly by port/starboard
    # symmetry; remove the O(1e-5) numerical residue of the BEM.
    axial = np.isclose(np.sin(np.radians(headings_deg)), 0.0, atol=1e-9)
    rao[np.ix_(axial, np.arange(len(omegas)), [1, 3, 5])] = 0.0

    info.update(
        {
            "t_bem_s": t_bem,
            "t_total_s": time.perf_counter() - t0,
            "omega_roll_n": omega_n,
            "b44_visc": float(b_visc[3, 3]),
            "b44_crit": float(b44_crit),
            "roll_damping_ratio": float(roll_damping_ratio),
            "c33": float(c[2, 2]),
            "c44": float(c[3, 3]),
            "c55": float(c[4, 4]),
            "capytaine_version": cpt.__version__,
            "mesh_resolution": tuple(mesh_resolution),
            "lid": bool(lid),
        }
    )
    return {"omega": omegas, "heading_deg": headings_deg, "rao": rao, "info": info}


def csv_header(result: dict, hull: KCSHullParticulars, command: str = "") -> str:
    """Provenance lines for the table's ``#`` header (generator, hull, mesh, conventions)."""
    info = result["info"]
    hp = ", ".join(f"{k}={v:g}" for k, v in dataclasses.asdict(hull).items())
    lines = [
        "generator: ahc_env.vessel.hydro.compute_kcs_rao (Capytaine BEM, zero speed, infinite depth)",
        f"command: {command}" if command else "command: python -m ahc_env.vessel.hydro.compute_kcs_rao",
        f"capytaine_version: {info['capytaine_version']}",
        f"hull: KCS-like analytic form (ahc_env.vessel.hydro.kcs_hull): {hp}",
        f"mesh: (n_x, n_girth, n_transom)={info['mesh_resolution']}, "
        f"hull panels={info['n_panels_hull']}, lid panels={info['n_panels_lid']} "
        f"(irregular-frequency lid={'yes' if info['lid'] else 'no'}), xOz symmetry",
        f"hydrostatics: V_mesh={info['volume']:.1f} m^3, LCB={info['lcb']:.3f} m, "
        f"rho={RHO:g} kg/m^3, g={G:g} m/s^2, mass={info['mass']:.6e} kg",
        f"mass properties: CG=({info['cog'][0]:.3f}, 0, {info['cog'][2]:.3f}) m from (midship, CL, WL); "
        f"kxx={KXX:g} m, kyy={KYY:g} m, kzz={KZZ:g} m (about CG)",
        f"stiffness about origin: C33={info['c33']:.6e} N/m, C44=rho*g*V*GM={info['c44']:.6e} N m "
        f"(GM={GM:g} m imposed), C55={info['c55']:.6e} N m",
        "dofs: 6 rigid dofs about origin (waterline, centreline, midship); surge/sway/yaw free (no restoring)",
        f"roll damping: potential + viscous B44={info['b44_visc']:.6e} N m s = "
        f"{info['roll_damping_ratio']:g} x critical ({info['b44_crit']:.6e}); "
        f"roll natural frequency {info['omega_roll_n']:.4f} rad/s",
        "heading: direction of wave propagation from +x (fwd) towards +y (port), deg; "
        "180=head, 90=beam (waves towards port), 0=following; 225 = mirror of 135 with roll negated",
        "phase: time factor exp(+i omega t), unit wave crest at origin at t=0 "
        "(= complex conjugate of Capytaine's exp(-i omega t) RAO); low-frequency limits "
        "heave->1, pitch->+i k cos(heading), roll->-i k sin(heading)",
        "dofs/units: heave of body origin [m/m] (+z up); roll, pitch right-handed about +x, +y [rad/m]; "
        "z(x,y) = heave + y*roll - x*pitch; omega [rad/s]",
    ]
    return "\n".join(lines)


def to_rao_table(result: dict, source: str = "capytaine") -> RaoTable:
    """The heave, roll and pitch columns of :func:`solve`'s result as a :class:`RaoTable`."""
    order = np.argsort(result["omega"])
    rao = result["rao"][:, order, :]
    return RaoTable(result["omega"][order], result["heading_deg"], heave=rao[..., 2],
                    roll=rao[..., 3], pitch=rao[..., 4], source=source)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output CSV path")
    ap.add_argument("--n-freq", type=int, default=50, help="number of frequencies in 0.03..1.5 rad/s")
    ap.add_argument("--omega-min", type=float, default=0.03)
    ap.add_argument("--omega-max", type=float, default=1.5)
    ap.add_argument(
        "--roll-damping-ratio",
        type=float,
        default=DEFAULT_ROLL_DAMPING_RATIO,
        help="viscous roll damping, fraction of critical (default %(default)s)",
    )
    ap.add_argument(
        "--panels",
        default="medium",
        help="mesh preset (%s) or 'NX,NGIRTH,NTRANSOM'" % ", ".join(MESH_PRESETS),
    )
    ap.add_argument("--no-lid", action="store_true", help="disable the irregular-frequency lid")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args(argv)

    if args.panels in MESH_PRESETS:
        res = MESH_PRESETS[args.panels]
    else:
        res = tuple(int(v) for v in args.panels.split(","))
        if len(res) != 3:
            ap.error("--panels must be a preset or three integers")
    omegas = np.linspace(args.omega_min, args.omega_max, args.n_freq)
    result = solve(
        DEFAULT_KCS,
        omegas=omegas,
        roll_damping_ratio=args.roll_damping_ratio,
        mesh_resolution=res,  # type: ignore[arg-type]
        lid=not args.no_lid,
        n_threads=args.threads,
    )
    cmd = "python -m ahc_env.vessel.hydro.compute_kcs_rao " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    write_rao_csv(to_rao_table(result, args.out), args.out, header=csv_header(result, DEFAULT_KCS, cmd))
    info = result["info"]
    print(
        f"wrote {args.out}: {len(omegas)} freq x {len(HEADINGS_DEG)} headings, "
        f"{info['n_panels_hull']} hull + {info['n_panels_lid']} lid panels, "
        f"BEM {info['t_bem_s']:.1f} s, total {info['t_total_s']:.1f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
