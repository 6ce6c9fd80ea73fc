"""``tetrad units FILE`` (alias ``describe``): the columns, units and provenance of a product.

For a parquet file: one line per column (name, dtype, unit from the field metadata,
description when there is one), then the ``tetrad`` provenance record (stage, version,
argv, inputs with their SHA-256, parameters, quality counts).  For a JSON product
(tiltdrift.json, performance.json, decode.json, ...): one line per member, nested
objects flattened to dotted names (``north.drift_deg_per_hr``), with its JSON type and
the unit its name carries by the project's naming rule (``*_s`` -> ``s``,
``*_deg_per_hr`` -> ``deg/hr``, ...), then its ``provenance`` member.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pipeline.commands.args import StageParser, run_stage
from tetradcore.errors import TetradError

STAGE = "units"

READS = ("FILE: a parquet file (state, fast, truth, dme, residuals, parity) or a JSON product",)
WRITES = ("nothing: the description on stdout",)

#: Name suffix -> unit, longest first: the naming rule "units in every name holding a quantity".
SUFFIX_UNITS = (
    ("_deg_per_hr", "deg/hr"), ("_rad_per_s", "rad/s"), ("_ftps2", "ft/s^2"), ("_mps2", "m/s^2"),
    ("_ftps", "ft/s"), ("_mps", "m/s"), ("_knots", "kn"), ("_nmi", "n.mi."), ("_arcsec", "arcsec"),
    ("_counts", "count"), ("_mhz", "MHz"), ("_hz", "Hz"), ("_min", "min"), ("_deg", "deg"),
    ("_rad", "rad"), ("_ft", "ft"), ("_m", "m"), ("_s", "s"),
)


def unit_of_name(name: str) -> str:
    """The unit a member's name carries (``drift_deg_per_hr`` -> ``deg/hr``), ``""`` if none."""
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix) and len(name) > len(suffix):
            return unit
    return ""


def _json_type(value) -> str:
    return {dict: "object", list: "array", str: "string", bool: "bool", int: "int", float: "float",
            type(None): "null"}.get(type(value), type(value).__name__)


def _members(obj: dict, prefix: str = "", depth: int = 0):
    """(dotted name, JSON type, unit) of the members of a JSON object, objects flattened
    (three levels deep at most; deeper ones, and arrays, are one line each)."""
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value and depth < 3:
            yield from _members(value, f"{name}.", depth + 1)
        else:
            kind = f"array[{len(value)}]" if isinstance(value, list) else _json_type(value)
            yield name, kind, unit_of_name(str(key)) or "-"


def _table(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> list[str]:
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return [fmt.format(*header).rstrip(), *(fmt.format(*r).rstrip() for r in rows)]


def _provenance_lines(prov: dict) -> list[str]:
    if not prov:
        return ["provenance: none recorded"]
    lines = ["provenance:"]
    for key in ("stage", "version"):
        lines.append(f"  {key:<10} {prov.get(key, '')}")
    lines.append(f"  {'argv':<10} {' '.join(str(a) for a in prov.get('argv', []))}")
    inputs = prov.get("inputs") or {}
    lines.append(f"  {'inputs':<10} {'none' if not inputs else ''}".rstrip())
    for name, rec in inputs.items():
        lines.append(f"    {name}: {rec.get('path', '')} (sha256 {str(rec.get('sha256', ''))[:16]}...)")
    for key in ("parameters", "quality"):
        value = prov.get(key) or {}
        lines.append(f"  {key:<10} {json.dumps(value, sort_keys=True) if value else 'none'}")
    return lines


def describe_parquet(path: Path) -> list[str]:
    """The lines ``tetrad units`` prints for a parquet file."""
    import pyarrow.parquet as pq

    from tetradcore.io import PROVENANCE_KEY

    try:
        meta = pq.read_metadata(path)
        schema = meta.schema.to_arrow_schema()
    except Exception as exc:  # pyarrow raises several types for a non-parquet file
        raise TetradError(f"{path}: not a parquet file ({exc.__class__.__name__}: {' '.join(str(exc).split())})") from None
    rows = []
    for f in schema:
        m = f.metadata or {}
        rows.append((f.name, str(f.type), m.get(b"unit", b"").decode() or "?", m.get(b"description", b"").decode()))
    raw = (schema.metadata or {}).get(PROVENANCE_KEY)
    prov = json.loads(raw) if raw else {}
    return [f"{path}: parquet, {meta.num_rows} rows, {len(rows)} columns",
            *_table(rows, ("column", "dtype", "unit", "description")), *_provenance_lines(prov)]


def describe_json(path: Path) -> list[str]:
    """The lines ``tetrad units`` prints for a JSON product."""
    from pipeline.flightdir import read_json_object  # pandas and pyarrow: not for --help

    obj = read_json_object(path)
    prov = obj.get("provenance") if isinstance(obj.get("provenance"), dict) else {}
    rows = list(_members({k: v for k, v in obj.items() if k != "provenance"}))
    return [f"{path}: JSON, {len(rows)} members (units from the member names)",
            *_table(rows, ("member", "type", "unit")), *_provenance_lines(prov)]


def build_parser(prog: str = STAGE) -> StageParser:
    p = StageParser(prog, reads=READS, writes=WRITES, description=(
        "Print the columns of a tetrad product with their dtype and unit, then its provenance "
        "(stage, version, argv, inputs, parameters). Parquet files: units from the field "
        "metadata; JSON products: units from the member names."))
    p.add_argument("file", metavar="FILE", help="a parquet file or a JSON product of a flight folder")
    return p


def main(argv: list[str] | None = None, prog: str = STAGE) -> int:
    """Parse, describe the file on stdout; the exit code (2 for a missing or unreadable file)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(prog).parse_args(argv)
    path = Path(args.file)
    if not path.is_file():
        raise TetradError(f"{path}: no such file")
    with open(path, "rb") as fh:
        magic = fh.read(4)
    lines = describe_parquet(path) if magic == b"PAR1" else describe_json(path)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], STAGE))
