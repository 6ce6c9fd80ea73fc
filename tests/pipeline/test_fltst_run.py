"""fltst as a library: :func:`pipeline.fltst.run` with plain arguments, the command over it,
and decode.json against the content written before the stage was split into pipeline.decode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline import fltst
from pipeline.commands import fltst as fltst_cmd
from tapeformat import simh
from tapeformat.faults import FaultRates
from tapeformat.reader import read_tape
from tests.support.fltst_tapes import RunSpec, write_run_tape
from tetradcore.errors import EXIT_DEGRADED, TetradError

ROOT = Path(__file__).resolve().parents[2]
#: decode.json of both runs of the tape of :func:`_golden_tape` (tape path removed), as
#: written by fltst before its split into pipeline.decode, when ``records`` and
#: ``run.noise_records`` still had one entry per item (compared through :func:`_ungroup`)
GOLDEN = Path(__file__).with_name("fltst_decode_golden.json")
HARSH = FaultRates(flip=5e-3, burst=3e-2, random=2e-5, lost=3e-2, bad=1e-2, bad_bytes=1e-2, bad_short=1e-2, noise=2e-2)


def _golden_tape(path: Path) -> None:
    """Two runs with harsh faults: rejected, repaired and noise records, lost blocks, spikes and garbled sums."""
    specs = (RunSpec(n_align=10, n_nav=150, marks={60.0: 4, 140.0: 2}), RunSpec(n_align=5, n_nav=30, run=2, marks={}))
    write_run_tape(path, specs, faults=HARSH, rng=np.random.default_rng(13))


@pytest.fixture(scope="module")
def golden_tape(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("golden")
    _golden_tape(d / "t.tap")
    return d / "t.tap"


def _ungroup(entries: list[dict], items: list[dict], shared: tuple[str, ...]) -> list[dict]:
    """``items`` (one per item, as once written) after checking that the grouped ``entries``
    account for them: a single entry is its item; a range (``count``) stands for that many
    consecutive items, from ``offset`` to ``last_offset``, whose lengths sum to ``bytes``,
    which share its ``shared`` fields, are plain (no repair, no note) and, for records, have
    STATE rows ``row`` .. ``last_row`` consecutive (or none)."""
    k = 0
    for e in entries:
        n = e.get("count", 1)
        group = items[k:k + n]
        k += n
        if "count" not in e:
            assert [e] == group
            continue
        assert n >= 2 and len(group) == n
        assert (group[0]["offset"], group[-1]["offset"]) == (e["offset"], e["last_offset"])
        assert sum(g["length"] for g in group) == e["bytes"]
        assert all(g[f] == e[f] for g in group for f in shared)
        if "row" in e:
            assert all(g["words_repaired"] == g["bits_repaired"] == 0 and g["note"] == "" for g in group)
            rows = [g["row"] for g in group]
            assert rows == ([-1] * n if e["row"] == -1 else list(range(e["row"], e["last_row"] + 1)))
    assert k == len(items)
    return items


def test_decode_json_equals_the_content_before_the_split(golden_tape, tmp_path):
    res = fltst.run(golden_tape, tmp_path, run="all")
    want = json.loads(GOLDEN.read_text())
    assert [r.run for r in res.runs] == [1, 2]
    for r in res.runs:
        got = json.loads(r.files.decode.read_text())
        header = json.loads(r.files.header.read_text())
        assert got.pop("flight_id") == f"{header['flight']} run {header['run']}"     # the flight's identifier
        assert r.files.decode == tmp_path / f"run{r.run}" / "decode.json"
        assert got["tape"]["path"] == str(golden_tape)
        got["tape"]["path"] = None
        old = want[f"run{r.run}"]
        got["records"] = _ungroup(got["records"], old["records"], ("kind", "bad", "status", "reason", "run"))
        got["run"]["noise_records"] = _ungroup(got["run"]["noise_records"], old["run"]["noise_records"], ())
        assert got == old
        assert list(got) == ["tape", "run", "records"]
    # the fixture exercises what decode.json reports
    run1 = want["run1"]["run"]
    assert run1["records_rejected"] and run1["gaps"] and run1["noise_records"] and run1["fast"]["garbled_replaced"]
    # and the grouping: ranges of used records between the repaired and rejected ones
    ranges = [e for e in json.loads(res.runs[0].files.decode.read_text())["records"] if "count" in e]
    assert ranges and sum(e["count"] for e in ranges) > 50 and {e["status"] for e in ranges} >= {"used"}


def test_run_returns_what_the_command_prints(golden_tape, tmp_path, capsys):
    argv = [str(golden_tape), "-o", str(tmp_path / "cmd"), "--run", "all", "--every", "30"]
    rc = fltst_cmd.main(argv)
    out, err = capsys.readouterr()
    res = fltst.run(golden_tape, tmp_path / "cmd", run="all", every_s=30.0, repair=True, argv=argv)
    assert rc == res.exit_code == EXIT_DEGRADED and res.degraded
    assert (out + err).splitlines() == res.lines
    assert err.splitlines() == [r.line for r in res.runs if r.degraded]
    for r in res.runs:
        rep = json.loads(r.files.decode.read_text())["run"]
        assert (r.blocks, r.fast_frames, r.slow_words_repaired, r.spikes_repaired) == (
            rep["rows"], rep["fast"]["frames"], rep["words_repaired"], rep["fast"]["spikes_repaired"])
        assert r.line == (f"tetrad fltst: run {r.run}: {r.blocks} blocks, {r.fast_frames} fast frames, "
                          f"{r.slow_words_repaired} slow words and {r.spikes_repaired} raw-sum spikes repaired"
                          f"; LOST DATA: {', '.join(r.lost)} (see {r.folder / 'decode.json'})")
        perf = json.loads(r.files.performance.read_text())
        header = json.loads(r.files.header.read_text())
        assert perf.pop("flight_id") == f"{header['flight']} run {header['run']}"     # the flight's identifier
        assert r.performance.as_dict() == perf
    assert res.paths and all(p.is_file() for p in res.paths)
    assert {p.name for p in res.paths} == {"state.parquet", "fast.parquet", "header.json", "decode.json",
                                           "fltst.txt", "performance.json"}


def test_run_defaults_and_a_clean_tape(tmp_path):
    write_run_tape(tmp_path / "t.tap", (RunSpec(n_align=5, n_nav=40, marks={}),))
    res = fltst.run(tmp_path / "t.tap")                     # run 1, into the tape's folder
    assert res.exit_code == 0 and not res.degraded and res.output == tmp_path
    assert [r.run for r in res.runs] == [1] and res.runs[0].folder == tmp_path and not res.runs[0].lost
    assert res.lines == [f"tetrad fltst: {res.runs[0].summary}"] and "LOST DATA" not in res.lines[0]
    no_repair = fltst.run(tmp_path / "t.tap", tmp_path / "nr", run=1, repair=False)
    assert no_repair.runs[0].spikes_repaired == 0


@pytest.mark.parametrize("kwargs,message", [({"every_s": 0.0}, "--every 0: must be a positive"),
                                             ({"run": 2}, "no run 2 (the tape holds 1 run)"),
                                             ({"run": "x"}, "--run 'x': expected a run number or 'all'")])
def test_run_bad_arguments_raise_one_line(tmp_path, kwargs, message):
    write_run_tape(tmp_path / "t.tap", (RunSpec(n_align=5, n_nav=20, marks={}),))
    with pytest.raises(TetradError, match=message.replace("(", r"\(").replace(")", r"\)")):
        fltst.run(tmp_path / "t.tap", tmp_path, **kwargs)


def test_command_module_help():
    res = subprocess.run([sys.executable, "-m", "pipeline.commands.fltst", "--help"], capture_output=True, text=True,
                         cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("usage: tetrad fltst") and "--no-repair" in res.stdout


def test_decode_json_of_a_tape_of_framed_noise_stays_small(tmp_path):
    """20,000 noise records (1-17 random bytes, framed) inside the run: decode.json is a few
    kB (one range each in ``records`` and ``run.noise_records``), every noise record is still
    counted, and the exit code is the clean tape's (noise is inserted garbage, not lost data)."""
    n = 20_000
    write_run_tape(tmp_path / "t.tap", (RunSpec(n_align=5, n_nav=40, marks={}),))
    img = (tmp_path / "t.tap").read_bytes()
    assert img[-12:] == bytes(8) + b"\xff" * 4                     # mark, mark, end of medium
    rng = np.random.default_rng(7)
    lengths = rng.integers(1, 18, n)
    noise = b"".join(simh.frame_record(rng.bytes(int(k))) for k in lengths)
    (tmp_path / "t.tap").write_bytes(img[:-12] + noise + img[-12:])
    res = fltst.run(tmp_path / "t.tap", tmp_path / "out")
    assert res.exit_code == 0 and not res.degraded and res.runs[0].blocks == 45
    path = res.runs[0].files.decode
    assert path.stat().st_size < 20_000
    rep = json.loads(path.read_text())
    assert rep["run"]["records_rejected"] == rep["run"]["rejected_by_reason"]["noise record"] == n
    assert [{k: e[k] for k in ("count", "bytes")} for e in rep["run"]["noise_records"]] == [
        {"count": n, "bytes": int(lengths.sum())}]
    noise_entries = [e for e in rep["records"] if e["reason"] == "noise record"]
    assert [(e["count"], e["bytes"], e["status"]) for e in noise_entries] == [(n, int(lengths.sum()), "rejected")]
    assert sum(e.get("count", 1) for e in rep["records"]) == len(read_tape(tmp_path / "t.tap").records.offset)


def test_a_fifo_is_decoded_once_like_the_file(tmp_path):
    """A tape piped through a FIFO (read once, as a stream) decodes to the same STATE as the
    file, without waiting forever to hash it again; its sha256 is recorded as unknown."""
    import os
    import threading

    from tetradcore.io import read_parquet

    src = tmp_path / "src.tap"
    write_run_tape(src, None)
    fifo = tmp_path / "pipe.tap"
    os.mkfifo(fifo)
    writer = threading.Thread(target=lambda: fifo.write_bytes(src.read_bytes()), daemon=True)
    writer.start()
    by_pipe = fltst.run(fifo, tmp_path / "pipe")
    writer.join(timeout=10)
    by_file = fltst.run(src, tmp_path / "file")
    assert by_pipe.exit_code == by_file.exit_code == 0
    assert read_parquet(tmp_path / "pipe" / "state.parquet").equals(read_parquet(tmp_path / "file" / "state.parquet"))
    assert json.loads((tmp_path / "pipe" / "decode.json").read_text())["tape"]["sha256"] is None


def test_performance_json_names_its_flight(tmp_path):
    """Every JSON product carries the flight's identifier: performance.json's is header.json's flight and run."""
    src = tmp_path / "t.tap"
    write_run_tape(src, None)
    fltst.run(src, tmp_path / "o")
    header = json.loads((tmp_path / "o" / "header.json").read_text())
    perf = json.loads((tmp_path / "o" / "performance.json").read_text())
    assert perf["flight_id"] == f"{header['flight']} run {header['run']}" and header["flight"]
