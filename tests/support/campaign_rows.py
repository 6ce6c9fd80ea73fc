"""A test-only stand-in for the campaign file and its row -> plan mapping.

The engine's tests run on three rows of the campaign file's columns (docs/campaign.md),
read by the real loader (:func:`reference.campaign.parse_campaign`) but each mapped onto
a *short* plan built here (the report's flights last an hour or more): a 10-minute static
laboratory run and two 20-minute local flights around Moffett Field (one tetrad, one
triad), so that a whole campaign takes seconds.  The report's figures in the rows are
those of real table rows (Table 13 run 1 of 12/7/77; Tables 9-10, 4/07/80 and
4/15/80), the durations are the stand-in's own.
"""

from __future__ import annotations

from reference.campaign import CampaignRow, parse_campaign

CSV = """\
flight_id,kind,table,year,date,aircraft,mode,align_heading_deg,align_duration_min,nav_duration_s,flight_duration_s,gyro_data_s,area,references,report_error_growth_kn,report_north_drift_deg_per_hr,report_north_tilt_deg,report_east_drift_deg_per_hr,report_east_tilt_deg,report_gpmax_counts,report_gpmin_counts,report_apmax_counts,report_apmin_counts,report_final_north_velocity_error_ft_per_s,report_final_east_velocity_error_ft_per_s,report_final_velocity_error_kn,report_final_north_position_error_nmi,report_final_east_position_error_nmi,report_final_position_error_nmi,in_report_stats,malfunction,note
L77-1207-1,lab,13,1977,1977-12-07,LAB,tetrad,0,3,600,,600,lab-static,none,,,,,,,,,,,,0.8,,,,true,,stand-in: Table 13 run 1 (nav shortened)
F80-0407,flight,9,1980,1980-04-07,UH-1H,tetrad,320,3,1200,1000,600,moffett-area,dme,1.34,-0.0122,-0.0067,-0.0187,0.0028,4,-4,2,-2,-3.0,3.875,2.90,-2.04,0.81,2.23,true,,stand-in: Table 9-10 4/07/80 (durations shortened)
F80-0415,flight,9,1980,1980-04-15,UH-1H,triad,140,3,1200,1000,600,moffett-area,dme,2.26,-0.0013,-0.0065,-0.0376,0.0052,4,-4,2,-2,-4.5,7.25,5.06,-2.34,0.81,2.48,true,,stand-in: Table 9-10 4/15/80 (durations shortened)
"""


def load_rows(text: str = CSV) -> list[CampaignRow]:
    """The rows of a CSV text in the campaign file's columns, read by the real loader."""
    return parse_campaign(text, "<stand-in rows>")


def _lab_plan(row: CampaignRow) -> str:
    return f"""\
name = "{row.flight_id}"
description = "stand-in: static laboratory run"
date = "{row.date}"
start_utc = "19:00:00"
aircraft = "LAB"
flight = "{row.flight_id}"
start = "MOFFETT-A"
start_offset_m = [-380.0, -820.0]

[alignment]
duration_s = {row.align_duration_min * 60:.0f}
heading_deg = {row.align_heading_deg:g}
rotor = false

[[runs]]
mode = "{row.mode}"

[[legs]]
type = "static"
duration_s = {row.nav_duration_s:.0f}
"""


def _flight_plan(row: CampaignRow) -> str:
    return f"""\
name = "{row.flight_id}"
description = "stand-in: short local flight around Moffett Field"
date = "{row.date}"
start_utc = "18:00:00"
aircraft = "{row.aircraft}"
flight = "{row.flight_id}"
start = "MOFFETT-A"

[alignment]
duration_s = {row.align_duration_min * 60:.0f}
heading_deg = {row.align_heading_deg:g}
rotor = true

[[runs]]
mode = "{row.mode}"

[[legs]]
type = "ground"
duration_s = 30

[[legs]]
type = "takeoff"

[[legs]]
type = "cruise"
lat_deg = 37.47
lon_deg = -122.08
speed_kt = 80
altitude_ft = 1500

[[legs]]
type = "cruise"
lat_deg = 37.47
lon_deg = -121.98
speed_kt = 80
altitude_ft = 1500

[[legs]]
type = "cruise"
to = "MOFFETT-D"
speed_kt = 70
altitude_ft = 1000

[[legs]]
type = "land"
at = "MOFFETT-B"
approach_kt = 40
duration_s = 60
"""


def plan_toml(row: CampaignRow) -> str:
    """The stand-in's plan of a row as TOML text (lab rows: static; flights: a short loop)."""
    return _lab_plan(row) if row.kind == "lab" else _flight_plan(row)
