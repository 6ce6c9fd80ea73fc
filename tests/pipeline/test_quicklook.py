"""tetrad quicklook: summary, table options, hex dumps, exit codes, bad input."""

from __future__ import annotations

import re

import pytest

from pipeline.cli import main as tetrad
from pipeline.commands import quicklook as quicklook_cmd
from tapeformat import FaultRates, read_tape, tape_bytes
from tapeformat.synth import main as synth_main
from tests.support.tape_runs import medium_runs


@pytest.fixture(scope="module")
def tapes(tmp_path_factory):
    d = tmp_path_factory.mktemp("ql")
    clean = d / "clean.tap"
    clean.write_bytes(tape_bytes(medium_runs())[0])
    faulty = d / "faulty.tap"
    faulty.write_bytes(tape_bytes(medium_runs(), FaultRates(flip=0.01, lost=0.05, noise=0.05),
                                  __import__("numpy").random.default_rng(2))[0])
    return clean, faulty


def _table_lines(text):
    return [ln for ln in text.splitlines() if re.match(r"^\s+\d+ (nav|align),", ln)]


def test_clean_tape_exit_0_and_lists_everything(tapes, capsys):
    clean, _ = tapes
    assert quicklook_cmd.main([str(clean)]) == 0
    out = capsys.readouterr().out
    assert "2 run(s), logical end of tape found" in out
    assert "rejected 0" in out and "observer marks 4" in out
    assert "flight 'SYNTH-1'  date 1979-03-15  aircraft 'UH-1H'  run 1" in out
    assert "schedule 0: from 0 s, N=8 D=1: gsum1 gsum2 gsum3 gsum4 asum1 asum2 asum3 asum4" in out
    assert len(_table_lines(out)) == 120
    assert "event1" in out and "event4" in out


def test_every_run_limit(tapes, capsys):
    clean, _ = tapes
    assert quicklook_cmd.main([str(clean), "--every", "7", "--run", "2", "--limit", "5"]) == 0
    out = capsys.readouterr().out
    lines = _table_lines(out)
    assert len(lines) == 5 and "run 1 (" not in out and "run 2 (" in out
    assert [int(ln.split()[0]) for ln in lines] == [2000, 2007, 2014, 2021, 2028]


def test_faulty_tape_prints_summary_and_exits_1(tapes, capsys):
    _, faulty = tapes
    assert quicklook_cmd.main([str(faulty), "--limit", "3"]) == 1
    out = capsys.readouterr().out
    tape = read_tape(faulty)
    c = tape.counts()
    assert f"rejected {c['rejected']} (noise record: {c['rejected_by_reason']['noise record']})" in out
    assert "blocks missing" in out


def test_hex_raw_and_decoded(tapes, capsys):
    clean, _ = tapes
    assert quicklook_cmd.main([str(clean), "--hex", "--limit", "1", "--run", "1"]) == 0
    raw = capsys.readouterr().out
    assert "record at byte 0: 512 bytes, run 1, used" in raw
    assert re.search(r"^\s+4  abba abad bebb fffe", raw, re.M)      # complemented "TETRAD", 1
    assert quicklook_cmd.main([str(clean), "--hex", "--decoded", "--limit", "1"]) == 0
    dec = capsys.readouterr().out
    assert re.search(r"^\s+4  5445 5452 4144 0001", dec, re.M)
    assert dec.count("record at byte") == 2                          # one per run


def test_usage_errors(tapes, capsys):
    clean, _ = tapes
    assert tetrad(["quicklook", str(clean), "--every", "0"]) == 2
    assert tetrad(["quicklook", str(clean), "--run", "3"]) == 2
    assert tetrad(["quicklook", str(clean), "--decoded"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "tetrad quicklook: --every must be at least 1, got 0"
    assert err[1].endswith("--run 3: the tape has 2 run(s)")


def _bad_inputs(tmp_path):
    (tmp_path / "empty.tap").write_bytes(b"")
    (tmp_path / "text.tap").write_text("This is a text file, not a tape.\n" * 10)
    (tmp_path / "big.tap").write_bytes((2**31 - 16).to_bytes(4, "little") + bytes(1020))
    (tmp_path / "big8.tap").write_bytes((0x80000000 | 2**27).to_bytes(4, "little") + bytes(1020))
    (tmp_path / "2gb.tap").write_bytes((2**31).to_bytes(4, "little") + bytes(1020))
    (tmp_path / "adir").mkdir()
    return {
        "empty.tap": "byte 0: empty file, not a tape image",
        "text.tap": "byte 0: reserved length word (length word 0x73696854",
        "big.tap": "byte 0: reserved length word (length word 0x7FFFFFF0",
        "2gb.tap": "byte 0: corrupt length word (length word 0x80000000, trailing length word 0x00000000",
        "big8.tap": "byte 0: truncated (1020 of 134217732 bytes after the length word remain)",
        "adir": "byte 0: is a directory, not a tape image",
        "missing.tap": "byte 0: cannot open",
    }


def test_bad_input_one_line_exit_2(tmp_path, capsys):
    for name, message in _bad_inputs(tmp_path).items():
        path = tmp_path / name
        assert tetrad(["quicklook", str(path)]) == 2, name
        cap = capsys.readouterr()
        lines = cap.err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in cap.err, cap.err
        assert lines[0].startswith(f"tetrad quicklook: {path}: {message}"), lines[0]
        assert cap.out == ""


def test_synth_module_writes_a_two_run_faulty_tape(tmp_path, capsys):
    out = tmp_path / "s.tap"
    assert synth_main([str(out)]) == 0
    assert "2 runs; faults:" in capsys.readouterr().out
    tape = read_tape(out)
    assert len(tape.runs) == 2 and tape.counts()["observer_marks"] == 4
    assert quicklook_cmd.main([str(out), "--every", "50"]) == 1
