"""Response amplitude operators (RAOs) of a vessel: heave, roll and pitch per unit wave amplitude.

Conventions (those of the study's panel-code table, which the shipped KCS table follows):

- ``heading_deg`` is the wave incidence angle: 180 deg head seas (waves from the bow),
  90 deg beam seas, 0 deg following seas. Headings above 180 deg mirror the ones below:
  ``RAO(360 - b)`` has the same heave and pitch and the opposite roll.
- Heave in m/m, roll and pitch in rad/m, complex, for a wave elevation
  ``eta(t) = Re(a exp(i w t))`` at the body origin (waterline, centreline, midship): the
  response is ``Re(H a exp(i w t))``. The same complex convention makes
  ``H_winch = H3 + y H4 - x H5`` (eq. 6) the transfer function of net heave at ``(x, y)``.
"""

from __future__ import annotations

import csv
import functools
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DOFS = ("heave", "roll", "pitch")
_CSV_COLUMNS = (
    "omega_rad_s", "heading_deg",
    "heave_re_m_per_m", "heave_im_m_per_m",
    "roll_re_rad_per_m", "roll_im_rad_per_m",
    "pitch_re_rad_per_m", "pitch_im_rad_per_m",
)


@dataclass(frozen=True, eq=False)
class RaoTable:
    """Complex heave, roll and pitch RAOs on a frequency x heading grid.

    Parameters
    ----------
    omega_rad_s : ndarray, shape (F,)
        Strictly increasing circular frequencies, rad/s.
    heading_deg : ndarray, shape (H,)
        Strictly increasing headings in [0, 360), deg (convention in the module docstring).
    heave, roll, pitch : ndarray of complex, shape (H, F)
        RAOs: heave m/m, roll and pitch rad/m.
    source : str
        Where the table came from (file name, generator).
    """

    omega_rad_s: np.ndarray
    heading_deg: np.ndarray
    heave: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        omega = np.asarray(self.omega_rad_s, dtype=float)
        heading = np.asarray(self.heading_deg, dtype=float)
        for name, axis in (("omega_rad_s", omega), ("heading_deg", heading)):
            if axis.ndim != 1 or axis.size < 1:
                raise ValueError(f"{name} must be a non-empty 1-D array, got shape {axis.shape}")
            if not np.all(np.isfinite(axis)):
                raise ValueError(f"{name} contains NaN or inf")
            if np.any(np.diff(axis) <= 0):
                raise ValueError(f"{name} must be strictly increasing (sorted, no duplicates)")
        if omega.size < 2 or omega[0] <= 0:
            raise ValueError("omega_rad_s needs at least 2 frequencies, all > 0 rad/s")
        if heading[0] < 0 or heading[-1] >= 360:
            raise ValueError(f"heading_deg must lie in [0, 360), got [{heading[0]}, {heading[-1]}]")
        object.__setattr__(self, "omega_rad_s", omega)
        object.__setattr__(self, "heading_deg", heading)
        for dof in DOFS:
            values = np.asarray(getattr(self, dof), dtype=complex)
            if values.shape != (heading.size, omega.size):
                raise ValueError(
                    f"{dof} must have shape (n_headings, n_frequencies) = "
                    f"{(heading.size, omega.size)}, got {values.shape}"
                )
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{dof} RAO contains NaN or inf")
            values.setflags(write=False)
            object.__setattr__(self, dof, values)
        omega.setflags(write=False)
        heading.setflags(write=False)

    def at_heading(self, heading_deg: float) -> dict[str, np.ndarray]:
        """RAOs of each DOF at one heading (deg), linear in heading between table headings.

        Headings are periodic (360 deg = 0 deg; negative headings and headings above 360 wrap)
        and those above 180 deg come from the port-starboard mirror (``360 - b``, roll negated)
        where the table lacks them. Between the last heading and the first + 360 deg the
        interpolation wraps round (the shipped KCS table: 345 deg to 360 deg = 0 deg) when that
        arc is no wider than the widest gap inside the table; a table that leaves a wider arc
        uncovered (see :meth:`uncovered_arc`) raises ValueError for a heading inside it.
        At a table heading the result equals the table row exactly.
        """
        b = float(heading_deg)
        if not np.isfinite(b):
            raise ValueError(f"heading_deg must be finite, got {heading_deg!r}")
        b = _wrap_deg(b)
        headings, rao = self._circle
        arc = self.uncovered_arc()
        if arc is not None and _in_arc(b, arc):
            raise ValueError(
                f"heading_deg {heading_deg} is outside the table's headings {list(self.heading_deg)} "
                f"and their port-starboard mirrors (uncovered arc {arc[0]:g}-{arc[1]:g} deg)"
            )
        if arc is None and headings.size > 1:
            # close the circle: the first heading again at +360 deg
            headings = np.append(headings, headings[0] + 360.0)
            rao = {dof: np.concatenate([v, v[:1]]) for dof, v in rao.items()}
            if b < headings[0]:
                b += 360.0
        i = int(np.clip(np.searchsorted(headings, b, side="right") - 1, 0, max(headings.size - 2, 0)))
        if headings.size == 1:
            return {dof: v[0].copy() for dof, v in rao.items()}
        w = (b - headings[i]) / (headings[i + 1] - headings[i])
        return {dof: v[i] if w == 0.0 else (1.0 - w) * v[i] + w * v[i + 1] for dof, v in rao.items()}

    def uncovered_arc(self) -> tuple[float, float] | None:
        """The open arc of headings ``(start_deg, end_deg)`` that :meth:`at_heading` refuses.

        ``None`` when the table with its mirrors covers the whole circle: the wrap-round arc
        from the last heading to the first + 360 deg is no wider than the widest gap between
        consecutive headings. Otherwise the arc from the last heading round to the first
        (``end_deg`` may exceed 360: the arc passes 0 deg).
        """
        headings, _ = self._circle
        wrap = headings[0] + 360.0 - headings[-1]
        widest = float(np.max(np.diff(headings))) if headings.size > 1 else 0.0
        if headings.size > 1 and wrap <= widest + 1e-9:
            return None
        return float(headings[-1]), float(headings[0] + 360.0)

    @functools.cached_property
    def _circle(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        # built once per table: at_heading runs at every reset
        return self._full_circle()

    def _full_circle(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        mirrored = (360.0 - self.heading_deg) % 360.0
        extra = ~np.isin(np.round(mirrored, 9), np.round(self.heading_deg, 9))
        headings = np.concatenate([self.heading_deg, mirrored[extra]])
        order = np.argsort(headings)
        sign = {"heave": 1.0, "roll": -1.0, "pitch": 1.0}
        rao = {
            dof: np.concatenate([getattr(self, dof), sign[dof] * getattr(self, dof)[extra]])[order]
            for dof in DOFS
        }
        return headings[order], rao

    def transfer(self, omega_rad_s: np.ndarray, heading_deg: float) -> dict[str, np.ndarray]:
        """RAOs at arbitrary frequencies (linear in real and imaginary parts).

        Below the table's lowest frequency the values are held (heave tends to 1 m/m there);
        above the highest they are zero: the wave-frequency motions of a ship vanish there and
        holding a finite value would alias into the record.
        """
        w = np.asarray(omega_rad_s, dtype=float)
        at = self.at_heading(heading_deg)
        out = {}
        for dof, values in at.items():
            h = np.interp(w, self.omega_rad_s, values.real) + 1j * np.interp(w, self.omega_rad_s, values.imag)
            out[dof] = np.where(w > self.omega_rad_s[-1], 0.0, h)
        return out


def _wrap_deg(b: float) -> float:
    """``b`` in [0, 360) deg (``-1e-20 % 360`` is 360.0 in floating point, hence the second step)."""
    b %= 360.0
    return 0.0 if b >= 360.0 else b


def _in_arc(b: float, arc: tuple[float, float]) -> bool:
    """Whether ``b`` in [0, 360) lies strictly inside the arc ``(start, end)``, ``end`` maybe > 360."""
    start, end = arc
    return start < b < end or start < b + 360.0 < end


def read_rao_csv(path: str | os.PathLike[str]) -> RaoTable:
    """Read a RAO table in the project's CSV format.

    Columns ``omega_rad_s, heading_deg, heave_re_m_per_m, heave_im_m_per_m, roll_re_rad_per_m,
    roll_im_rad_per_m, pitch_re_rad_per_m, pitch_im_rad_per_m``; lines starting with ``#`` are
    comments. Every heading must list the same frequencies.
    """
    path = Path(path)
    text = path.read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    missing = [c for c in _CSV_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise ValueError(f"RAO table {path} lacks columns {missing}; expected {list(_CSV_COLUMNS)}")
    try:
        rows = np.array([[float(r[c]) for c in _CSV_COLUMNS] for r in reader])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"RAO table {path} has a non-numeric or missing value: {exc}") from None
    if rows.size == 0:
        raise ValueError(f"RAO table {path} has no data rows")
    if not np.all(np.isfinite(rows)):
        bad = int(np.argwhere(~np.isfinite(rows))[0, 0])
        raise ValueError(f"RAO table {path} has NaN or inf in data row {bad + 1}")
    headings = np.unique(rows[:, 1])
    blocks = [rows[rows[:, 1] == h] for h in headings]
    omega = blocks[0][:, 0]
    for h, block in zip(headings, blocks):
        if block.shape[0] != omega.size or not np.array_equal(block[:, 0], omega):
            raise ValueError(
                f"RAO table {path}: heading {h} deg does not list the same frequencies as heading "
                f"{headings[0]} deg in the same order"
            )
    if np.any(np.diff(omega) <= 0):
        raise ValueError(f"RAO table {path}: omega_rad_s must be strictly increasing within a heading")
    stack = np.stack(blocks)  # (H, F, 8)
    return RaoTable(
        omega, headings,
        heave=stack[:, :, 2] + 1j * stack[:, :, 3],
        roll=stack[:, :, 4] + 1j * stack[:, :, 5],
        pitch=stack[:, :, 6] + 1j * stack[:, :, 7],
        source=str(path),
    )


def write_rao_csv(table: RaoTable, path: str | os.PathLike[str], header: str = "") -> None:
    """Write ``table`` in the CSV format of :func:`read_rao_csv`, atomically.

    ``header`` lines are written as ``#`` comments (provenance, units, conventions).
    """
    path = Path(path)
    buf = io.StringIO()
    for line in header.splitlines():
        buf.write(f"# {line}\n")
    buf.write(",".join(_CSV_COLUMNS) + "\n")
    for i, h in enumerate(table.heading_deg):
        for j, w in enumerate(table.omega_rad_s):
            values = [table.heave[i, j], table.roll[i, j], table.pitch[i, j]]
            parts = [f"{w:.8f}", f"{h:g}"] + [f"{p:.10e}" for v in values for p in (v.real, v.imag)]
            buf.write(",".join(parts) + "\n")
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def from_capytaine(rao: "object", source: str = "capytaine") -> RaoTable:
    """Convert a Capytaine RAO ``xarray.DataArray`` into a :class:`RaoTable`.

    ``rao`` is what ``capytaine.post_pro.rao(dataset, ...)`` returns: dims ``omega``,
    ``wave_direction`` (rad) and ``radiating_dof`` with ``Heave``, ``Roll``, ``Pitch`` among the
    DOFs, about the body origin. Capytaine's ``wave_direction`` is the direction the waves
    travel, from +x (bow) towards +y, which is this module's heading (180 deg: waves travelling
    aft, head seas); its time factor is ``exp(-i w t)``, so values are conjugated.
    """
    dims = set(getattr(rao, "dims", ()))
    needed = {"omega", "wave_direction", "radiating_dof"}
    if not needed <= dims:
        raise ValueError(f"Capytaine RAO needs dims {sorted(needed)}, got {sorted(dims)}")
    dofs = [str(d) for d in rao.coords["radiating_dof"].values]
    missing = [d for d in ("Heave", "Roll", "Pitch") if d not in dofs]
    if missing:
        raise ValueError(f"Capytaine RAO lacks radiating_dof {missing}; has {dofs}")
    omega = np.asarray(rao.coords["omega"].values, dtype=float)
    heading = np.round(np.degrees(np.asarray(rao.coords["wave_direction"].values, dtype=float)), 9) % 360.0
    order = np.argsort(heading)
    values = {
        dof: np.conj(np.asarray(rao.sel(radiating_dof=cap).transpose("wave_direction", "omega").values))[order]
        for dof, cap in (("heave", "Heave"), ("roll", "Roll"), ("pitch", "Pitch"))
    }
    return RaoTable(omega, heading[order], source=source, **values)
