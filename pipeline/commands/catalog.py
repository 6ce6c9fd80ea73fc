"""``tetrad catalog [landmarks|stations|sites]``: the reference catalogue as tables.

The landmarks (numbered as the EVENT word; what a plan's ``to``/``at``/``start`` names,
by number, short or full name), the DME/TACAN stations (what a plan's ``station`` names,
with frequency and tape frequency code) and the other reference sites, from
:mod:`reference.catalog`.  Positions in degrees, elevations in ft (the report's units).
"""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, run_stage
from tetradcore.units import FT_M

STAGE = "catalog"
TABLES = ("landmarks", "stations", "sites")

READS = ("the package's reference catalogue (reference/data/*.csv)",)
WRITES = ("nothing: tables on stdout",)


def _rows_landmarks():
    from reference import catalog

    head = ("no.", "short", "name", "lat, deg", "lon, deg", "elev, ft", "kind")
    rows = [(str(m.number), m.short, m.name, f"{m.lat_deg:.5f}", f"{m.lon_deg:.5f}", f"{m.alt_m / FT_M:.0f}", m.kind)
            for m in catalog.landmarks()]
    return head, rows


def _rows_stations():
    from reference import catalog

    head = ("name", "MHz", "code", "lat, deg", "lon, deg", "elev, ft", "from Crows Landing, n.mi.", "bearing, deg")
    rows = [(s.name, f"{s.freq_mhz:.2f}", str(s.freq_code), f"{s.lat_deg:.2f}", f"{s.lon_deg:.2f}",
             f"{s.alt_m / FT_M:.0f}", f"{s.table_range_nmi:.1f}", f"{s.table_bearing_deg:.0f}")
            for s in catalog.stations()]
    return head, rows


def _rows_sites():
    from reference import catalog

    head = ("name", "lat, deg", "lon, deg", "elev, ft", "note")
    rows = [(s.name, f"{s.lat_deg:.5f}", f"{s.lon_deg:.5f}", f"{s.alt_m / FT_M:.0f}", s.note) for s in catalog.sites()]
    return head, rows


#: table name -> (title, rows function).
_TABLES = {"landmarks": ("LANDMARKS (plan keys to/at/start)", _rows_landmarks),
           "stations": ("DME/TACAN STATIONS (plan key station)", _rows_stations),
           "sites": ("OTHER SITES", _rows_sites)}


def format_table(name: str) -> str:
    """One catalogue table as aligned text: a title line, the header, one line per entry."""
    title, rows_of = _TABLES[name]
    head, rows = rows_of()
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
    numeric = [all(_is_number(r[i]) for r in rows) for i in range(len(head))]

    def line(cells):
        return "  ".join(c.rjust(w) if num else c.ljust(w) for c, w, num in zip(cells, widths, numeric)).rstrip()

    return "\n".join([f"{title}: {len(rows)}", line(head), *(line(r) for r in rows)])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def build_parser() -> StageParser:
    p = StageParser(STAGE, reads=READS, writes=WRITES, description=(
        "Print the reference catalogue: landmarks (numbers and names a plan's to/at/start keys take), "
        "DME/TACAN stations (a plan's station key) and other sites. Default: all three."))
    p.add_argument("table", nargs="?", choices=TABLES, default=None, help="one table (default: all)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, print the table(s); the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    names = (args.table,) if args.table else TABLES
    print("\n\n".join(format_table(n) for n in names))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], STAGE))
