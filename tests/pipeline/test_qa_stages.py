"""QA: bad input to the ground stages gives one line on stderr and exit 2, never a traceback.

Each case here was found by running the installed ``tetrad`` command on flight folders
and tapes; the test runs the same command line in-process through :func:`pipeline.cli.main`
(the error contract lives there) and checks the exit code and the exact message.
"""

from __future__ import annotations

import pytest

from pipeline import cli
from tests.support.fltst_tapes import RunSpec, write_run_tape


def run(capsys, *argv):
    """Exit code and stderr lines of ``tetrad ARGV``."""
    rc = cli.main(list(argv))
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.fixture(scope="module")
def tape(tmp_path_factory):
    path = tmp_path_factory.mktemp("qa-tape") / "tape.tap"
    write_run_tape(path, (RunSpec(n_align=5, n_nav=30, marks={10.0: 1}),))
    return path


@pytest.mark.parametrize("every", ["nan", "inf", "0", "-1"])
def test_fltst_every_not_a_positive_number(capsys, tape, tmp_path, every):
    rc, err = run(capsys, "fltst", str(tape), "-o", str(tmp_path / "o"), "--every", every)
    assert rc == 2
    assert err == [f"tetrad fltst: --every {float(every):g}: must be a positive number of seconds"]


def test_fltst_output_folder_that_cannot_be_created(capsys, tape, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "sub"               # a folder below a regular file
    rc, err = run(capsys, "fltst", str(tape), "-o", str(out))
    assert rc == 2
    assert len(err) == 1 and err[0].startswith(f"tetrad fltst: {out}: cannot create the output folder (")
    assert not out.exists()


def test_fltst_then_yprgrf_on_a_short_tape(capsys, tape, tmp_path):
    """The good path of the cases below: a short tape reduces and plots (exit 0)."""
    out = tmp_path / "flight"
    assert run(capsys, "fltst", str(tape), "-o", str(out))[0] == 0
    assert run(capsys, "yprgrf", str(out))[0] == 0
    assert (out / "plots" / "yprgrf.png").stat().st_size > 1000


@pytest.fixture
def flight(tmp_path):
    from tests.pipeline.test_yprgrf import write_flight

    write_flight(tmp_path)
    return tmp_path


def test_yprgrf_output_with_an_unknown_image_format(capsys, flight):
    out = flight / "plot.txt"
    rc, err = run(capsys, "yprgrf", str(flight), "-o", str(out))
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(f"tetrad yprgrf: {out}: unknown image format '.txt' (use one of ")
    assert ".png" in err[0] and ".pdf" in err[0]
    assert not out.exists()


def test_yprgrf_output_that_cannot_be_written(capsys, flight):
    blocker = flight / "file"
    blocker.write_text("x")
    out = blocker / "plot.png"
    rc, err = run(capsys, "yprgrf", str(flight), "-o", str(out))
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(f"tetrad yprgrf: {out}: cannot write the plot (")


@pytest.mark.parametrize("opt", ["--start", "--end"])
@pytest.mark.parametrize("value", ["nan", "inf"])
def test_yprgrf_time_bounds_must_be_finite(capsys, flight, opt, value):
    rc, err = run(capsys, "yprgrf", str(flight), opt, value)
    assert rc == 2
    assert err == [f"tetrad yprgrf: {opt} {float(value)}: must be a finite navigation time, s"]


def test_yprgrf_other_formats_still_written(capsys, flight):
    out = flight / "plot.svg"
    assert run(capsys, "yprgrf", str(flight), "-o", str(out))[0] == 0
    assert out.read_text().lstrip().startswith("<?xml")


def test_yprgrf_missing_panel_column_is_degraded_with_one_line(capsys, tmp_path):
    from tests.pipeline.test_yprgrf import write_flight

    write_flight(tmp_path, drop=("alt_m",))
    rc, err = run(capsys, "yprgrf", str(tmp_path))
    assert rc == 1
    assert err == [f"tetrad yprgrf: warning: {tmp_path / 'state.parquet'}: no column alt_m; those panels are empty"]


def test_yprgrf_on_a_file_that_is_not_state(capsys, tmp_path):
    """fast.parquet copied as state.parquet: every panel would be empty (was exit 0)."""
    from tetradcore.io import provenance, write_parquet

    write_parquet(tmp_path / "state.parquet", {"t_s": [0.0, 0.025], "gsum1_counts": [1, 2]},
                  {"t_s": "s", "gsum1_counts": "counts"}, provenance("test", []))
    rc, err = run(capsys, "yprgrf", str(tmp_path))
    assert rc == 2
    assert err == [f"tetrad yprgrf: {tmp_path / 'state.parquet'}: none of the plotted columns "
                   "(vn_mps, ve_mps, alt_m, heading_deg, pitch_deg, roll_deg); not a STATE file?"]


@pytest.mark.parametrize("text", ["[1, 2]", "{bad json", "\"a string\""])
def test_yprgrf_with_an_unreadable_header_only_loses_the_title(capsys, flight, text):
    (flight / "header.json").write_text(text)
    rc, _ = run(capsys, "yprgrf", str(flight))
    assert rc == 0                                          # was a traceback (exit 3) for a JSON list
    assert (flight / "plots" / "yprgrf.png").stat().st_size > 1000


def test_simulate_negative_seed(capsys, tmp_path):
    rc, err = run(capsys, "simulate", "lab-static", "-o", str(tmp_path / "o"), "--seed", "-1")
    assert rc == 2                                  # was a numpy traceback (exit 3)
    assert err == ["tetrad simulate: --seed -1: must be a non-negative integer"]


def test_simulate_output_folder_that_cannot_be_created(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "sub"
    rc, err = run(capsys, "simulate", "lab-static", "-o", str(out))
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(f"tetrad simulate: {out}: cannot create the output folder (")


def test_yprgrf_on_an_empty_state(capsys, tmp_path):
    """A tape holding only its header: fltst writes a STATE without rows (exit 1);
    yprgrf said 'no state data between None s and None s (the data span no rows)'."""
    import pandas as pd

    from tests.pipeline.test_yprgrf import write_flight
    from tetradcore.io import provenance, write_parquet

    cols = write_flight(tmp_path, truth=False, fast=False)
    empty = {k: pd.Series(v).iloc[:0].to_numpy() for k, v in cols.items()}
    write_parquet(tmp_path / "state.parquet", empty, {k: "1" for k in empty}, provenance("test", []))
    rc, err = run(capsys, "yprgrf", str(tmp_path))
    assert rc == 2
    assert err == [f"tetrad yprgrf: {tmp_path / 'state.parquet'}: no rows (the tape held no slow blocks for this run)"]


def test_quicklook_lost_data_says_so_on_stderr(capsys, tmp_path):
    """Exit 1 (degraded) came with nothing on stderr: with stdout in a file (the Makefile's
    quicklook.txt) the user saw no sign of the lost data."""
    path = tmp_path / "t.tap"
    write_run_tape(path, (RunSpec(n_align=5, n_nav=30, marks={10.0: 1}),))
    data = path.read_bytes()
    (tmp_path / "cut.tap").write_bytes(data[: len(data) - 700])     # no logical end, last records cut
    rc, err = run(capsys, "quicklook", str(tmp_path / "cut.tap"))
    assert rc == 1 and len(err) == 1
    assert err[0].startswith(f"tetrad quicklook: {tmp_path / 'cut.tap'}: LOST DATA: ")
    assert "no logical end of tape (image cut short?)" in err[0]
    rc, err = run(capsys, "quicklook", str(path))
    assert rc == 0 and err == []


@pytest.mark.parametrize("start, end, window", [(99999.0, None, "from 99999.0 s on"), (None, -9999.0, "up to -9999.0 s"),
                                               (5000.0, 6000.0, "between 5000.0 s and 6000.0 s")])
def test_select_time_names_the_window_it_was_given(start, end, window):
    """mygraf --start 99999 said 'no fast data between 99999.0 s and None s'."""
    import pandas as pd

    from pipeline.flightdir import select_time
    from tetradcore.errors import TetradError

    df = pd.DataFrame({"t_s": [0.025, 1.0, 1200.0]})
    with pytest.raises(TetradError) as ei:
        select_time(df, start, end, what="fast")
    assert str(ei.value) == f"no fast data {window} (the data span 0.025 s to 1200.000 s)"
    with pytest.raises(TetradError, match=r"^--start nan: must be a finite navigation time, s$"):
        select_time(df, float("nan"), None)


@pytest.mark.parametrize("stage", ["mygraf", "foorea"])
def test_a_header_that_is_not_utf8_is_one_line(simulated_flight, tmp_path, stage, capsys):
    import shutil

    from pipeline import cli

    d = tmp_path / "f"
    shutil.copytree(simulated_flight("heli"), d)
    (d / "header.json").write_bytes(b'{"flight": "\xff\xfe"}')
    assert cli.main([stage, str(d)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "header.json: byte 12: not UTF-8 text" in err


@pytest.mark.parametrize("option", [["--fmin", "nan"], ["--fmin", "-1"], ["--resolution", "nan"], ["--resolution", "0"]])
def test_foorea_refuses_non_finite_frequencies(simulated_flight, option, capsys):
    from pipeline import cli

    assert cli.main(["foorea", str(simulated_flight("heli")), *option]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{option[0]} must be" in err
