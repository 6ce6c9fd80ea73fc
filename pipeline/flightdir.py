"""Load a flight folder (docs/files.md): STATE, FAST, header, truth and the calibration.

Every ground stage opens its folder here (:func:`open_folder`, :func:`flight_file`,
:func:`load_flight`), and the notebooks read a flight through :func:`load_flight`, so that
a missing folder, a file where a folder should be, or a missing file or column is reported
the same way everywhere: one :class:`~tetradcore.errors.TetradError` line naming the path
and what is wrong.

Examples
--------
>>> flight = load_flight("out/triangle", need=("fast", "header"))   # doctest: +SKIP
>>> flight.fast.head()                                              # doctest: +SKIP
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from tetradcore.assembly.calibration import Calibration
from tetradcore.errors import TetradError
from tetradcore.io import read_parquet

if TYPE_CHECKING:
    import pandas as pd

#: The raw-sum columns of fast.parquet, gyros 1-4 then accelerometers 1-4.
GSUM_COLUMNS = tuple(f"gsum{i}_counts" for i in range(1, 5))
ASUM_COLUMNS = tuple(f"asum{i}_counts" for i in range(1, 5))

#: Files of a flight folder this loader knows, by short name.
FILES = {
    "state": "state.parquet",
    "fast": "fast.parquet",
    "truth": "truth.parquet",
    "header": "header.json",
    "decode": "decode.json",
}

#: The command that writes each file of a flight folder: the remedy a missing-file message names.
WRITERS = {
    "state.parquet": "tetrad fltst",
    "fast.parquet": "tetrad fltst",
    "header.json": "tetrad fltst",
    "decode.json": "tetrad fltst",
    "truth.parquet": "tetrad simulate",
    "dme.parquet": "tetrad dmetoo",
    "residuals.parquet": "tetrad dmetoo",
}

#: Calibration fields (tetradcore.assembly.calibration.Calibration) and their shapes in header.json.
_CAL_FIELDS = {
    "gbias_deg_per_hr": (4,),
    "abias_ftps2": (4,),
    "gsf": (4,),
    "asf": (4,),
    "gaxes": (4, 3),
    "aaxes": (4, 3),
    "gweight_arcsec": (),
    "aweight_ftps": (),
}


@dataclass
class Flight:
    """The contents of one flight folder; a file not asked for or absent is ``None``.

    Attributes
    ----------
    path : the folder.
    state, fast, truth : pandas frames of state.parquet, fast.parquet, truth.parquet, each
        with ``attrs["units"]`` (column -> unit) and ``attrs["tetrad"]`` (the file's
        provenance), as :func:`tetradcore.io.read_parquet` sets them.
    header : the decoded header (header.json) as a dict.
    decode : the per-record decode report (decode.json) as a dict.
    calibration : the header's calibration as a :class:`tetradcore.assembly.calibration.Calibration`.
    """

    path: Path
    state: pd.DataFrame | None = None
    fast: pd.DataFrame | None = None
    truth: pd.DataFrame | None = None
    header: dict | None = None
    decode: dict | None = None
    calibration: Calibration | None = None
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def aircraft(self) -> str:
        """The header's aircraft identifier (``""`` when unknown), upper case, stripped."""
        return str((self.header or {}).get("aircraft", "")).strip().upper()

    @property
    def name(self) -> str:
        """A short title for plots: flight identifier and run, else the folder name."""
        return flight_id(self.header, self.path.name)


def read_json_object(path: Path) -> dict:
    """A JSON product of a flight folder (an object at the top level); a file that is not
    one is a :class:`TetradError` naming the file and the place (line, column or byte)."""
    try:
        with open(path, encoding="utf-8") as fh:
            obj = json.load(fh)
    except json.JSONDecodeError as exc:
        raise TetradError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise TetradError(f"{path}: byte {exc.start}: not UTF-8 text ({exc.reason})") from None
    if not isinstance(obj, dict):
        raise TetradError(f"{path}: expected a JSON object at the top level")
    return obj


def calibration_from_header(header: dict, path: str | Path = "header.json") -> Calibration:
    """The :class:`~tetradcore.assembly.calibration.Calibration` held in a decoded header.

    Parameters
    ----------
    header : the header.json object; its ``calibration`` member holds the fields of
        :class:`~tetradcore.assembly.calibration.Calibration` by name (``gbias_deg_per_hr``,
        ``abias_ftps2``, ``gsf``, ``asf``, ``gaxes``, ``aaxes``, ``gweight_arcsec``,
        ``aweight_ftps``).
    path : the file name used in error messages.

    Raises
    ------
    TetradError : the calibration or one of its fields is missing or has the wrong shape.
    """
    cal = header.get("calibration")
    if not isinstance(cal, dict):
        raise TetradError(f"{path}: no 'calibration' object in the header")
    values: dict[str, Any] = {}
    for name, shape in _CAL_FIELDS.items():
        if name not in cal:
            raise TetradError(f"{path}: calibration field {name!r} is missing")
        try:
            arr = np.asarray(cal[name], dtype=float)
        except (TypeError, ValueError):
            raise TetradError(f"{path}: calibration field {name!r} is not numeric") from None
        if arr.shape != shape:
            raise TetradError(f"{path}: calibration field {name!r} has shape {arr.shape}, expected {shape}")
        values[name] = float(arr) if shape == () else arr
    return Calibration(**values)


def calibration_to_header(cal: Calibration) -> dict:
    """The JSON form of a calibration, as :func:`calibration_from_header` reads it."""
    out = {}
    for name in _CAL_FIELDS:
        v = getattr(cal, name)
        out[name] = np.asarray(v).tolist() if np.ndim(v) else float(v)
    return out


def flight_id(header: Any, fallback: str = "") -> str:
    """A flight's identifier in every JSON product: the header's flight and run
    (``"TRI-790814 run 1"``), else ``fallback`` (the folder's name)."""
    if isinstance(header, dict):
        flight = str(header.get("flight", "") or "").strip()
        if flight:
            return f"{flight} run {header['run']}" if header.get("run") is not None else flight
    return fallback


def flight_id_of(folder: str | Path) -> str:
    """:func:`flight_id` of a flight folder, from its header.json (the folder's name when
    it has none or it cannot be read)."""
    d = Path(folder)
    try:
        header = json.loads((d / "header.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        header = None
    return flight_id(header, d.resolve().name)


def open_folder(path: str | Path) -> Path:
    """The flight folder ``path``, checked to be an existing folder.

    Raises
    ------
    TetradError : ``path`` does not exist, or is not a folder (one line naming it).
    """
    folder = Path(path)
    if folder.is_dir():
        return folder
    if folder.exists():
        raise TetradError(f"{folder}: not a flight folder but a file (a flight folder is what "
                          f"'tetrad fltst TAPE -o DIR' writes)")
    raise TetradError(f"{folder}: no such flight folder (run 'tetrad fltst TAPE -o {folder}' first)")


def flight_file(folder: str | Path, name: str, note: str = "") -> Path:
    """The path of file ``name`` in a flight folder, checked to exist.

    Parameters
    ----------
    folder : the flight folder (see :func:`open_folder`).
    name : the file name, e.g. ``state.parquet``.
    note : an extra remedy appended to the message (e.g. an option that needs no such file).

    Raises
    ------
    TetradError : the file does not exist; the message names the command that writes it
        (:data:`WRITERS`).
    """
    path = Path(folder) / name
    if not path.exists():
        writer = WRITERS.get(name)
        remedy = f"run '{writer}' first" if writer else "run the stage that writes it first"
        raise TetradError(f"{path}: no such file ({remedy}{'; ' + note if note else ''})")
    return path


def load_flight(
    path: str | Path,
    need: Sequence[str] = ("fast", "header"),
    want: Sequence[str] = ("state", "truth", "decode"),
    fast_columns: Sequence[str] = (),
) -> Flight:
    """Load a flight folder.

    Parameters
    ----------
    path : the flight folder (the output folder of ``tetrad fltst``).
    need : short names (``state``, ``fast``, ``truth``, ``header``, ``decode``) that
        must exist; a missing one is a :class:`TetradError`.
    want : short names loaded when present, silently ``None`` when absent.
    fast_columns : columns fast.parquet must hold (with ``t_s``).

    Returns
    -------
    Flight
        With ``calibration`` set whenever the header was loaded.

    Raises
    ------
    TetradError : the folder, a needed file, or a needed column is missing or unreadable.
    """
    folder = open_folder(path)
    unknown = [n for n in (*need, *want) if n not in FILES]
    if unknown:
        raise ValueError(f"unknown flight file {unknown[0]!r}; known: {', '.join(FILES)}")
    flight = Flight(path=folder)
    for name in dict.fromkeys((*need, *want)):
        file = flight_file(folder, FILES[name]) if name in need else folder / FILES[name]
        if not file.exists():
            continue
        flight.files[name] = file
        if name in ("header", "decode"):
            setattr(flight, name, read_json_object(file))
        else:
            required = ["t_s", *fast_columns] if name == "fast" else ["t_s"]
            setattr(flight, name, read_parquet(file, required=required))
    if flight.header is not None:
        flight.calibration = calibration_from_header(flight.header, flight.files["header"])
    return flight


def select_time(df: pd.DataFrame, start_s: float | None, end_s: float | None, what: str = "segment") -> pd.DataFrame:
    """Rows of ``df`` with ``start_s <= t_s <= end_s`` (either bound optional).

    Raises
    ------
    TetradError : the interval is empty or reversed, naming the data's time span.
    """
    for name, v in (("--start", start_s), ("--end", end_s)):
        if v is not None and not np.isfinite(v):
            raise TetradError(f"{name} {v}: must be a finite navigation time, s")
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise TetradError(f"--end {end_s:g} s is not after --start {start_s:g} s")
    t = df["t_s"].to_numpy()
    keep = np.ones(len(t), dtype=bool)
    if start_s is not None:
        keep &= t >= start_s
    if end_s is not None:
        keep &= t <= end_s
    if not keep.any():
        span = f"the data span {t[0]:.3f} s to {t[-1]:.3f} s" if len(t) else "the file has no rows"
        if start_s is not None and end_s is not None:
            window = f"between {start_s} s and {end_s} s"
        elif start_s is not None:
            window = f"from {start_s} s on"
        elif end_s is not None:
            window = f"up to {end_s} s"
        else:
            window = "at all"
        raise TetradError(f"no {what} data {window} ({span})")
    return df.loc[keep].reset_index(drop=True)
