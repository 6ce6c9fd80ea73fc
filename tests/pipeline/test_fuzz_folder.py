"""The readers of a flight folder on damaged files: state.parquet, fast.parquet and
header.json corrupted (bytes flipped), truncated, replaced by other bytes, or rewritten as
valid files whose content is wrong (a column of strings, of NaN or infinities, a column
left out, no rows; a header value of the wrong type).  Whatever the damage, every reading
stage (mygraf, foorea, yprgrf, dmetoo, llplot, gtonyk) ends with exit 0, 1 or 2, and exit 2
is one line on stderr (docs/reliability.md), never a traceback."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from pipeline import cli, fltst
from tests.support.fltst_tapes import RunSpec, write_run_tape
from tetradcore.errors import EXIT_USAGE
from tetradcore.io import read_parquet

STAGES = ("mygraf", "foorea", "yprgrf", "dmetoo", "llplot", "gtonyk")
FILES = ("state.parquet", "fast.parquet", "header.json")
#: bounded: 20 examples per test, no shrinking (a failure is reported as found)
FUZZ = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                phases=[Phase.explicit, Phase.reuse, Phase.generate])


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """A small decoded flight folder (a synthetic tape through fltst), DME reference included."""
    d = tmp_path_factory.mktemp("fuzzbase")
    write_run_tape(d / "t.tap", (RunSpec(n_align=3, n_nav=22, marks={}),))
    assert fltst.run(d / "t.tap", d / "f").exit_code == 0
    _run("dmetoo", d / "f")
    return d / "f"


def _run(stage: str, folder: Path) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main([stage, str(folder)])
    return rc, err.getvalue()


def _check(stage: str, folder: Path) -> None:
    rc, err = _run(stage, folder)
    assert rc in (0, 1, 2), (stage, rc, err)
    if rc == EXIT_USAGE:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"tetrad {stage}: "), (stage, err)
        assert "Traceback" not in err


@contextlib.contextmanager
def _copy(base: Path):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "f"
        shutil.copytree(base, folder)
        yield folder


#: (kind, position as a fraction of the file, bytes) of one byte-level damage
damage = st.tuples(st.sampled_from(("flip", "truncate", "replace", "splice")),
                   st.floats(0.0, 1.0), st.binary(min_size=1, max_size=64))


def _damage(data: bytes, kind: str, where: float, junk: bytes) -> bytes:
    at = min(int(where * len(data)), max(len(data) - 1, 0))
    if kind == "flip":
        return data[:at] + bytes(b ^ 0xFF for b in junk[:1]) + data[at + 1:] if data else junk
    if kind == "truncate":
        return data[:at]
    if kind == "replace":
        return junk
    return data[:at] + junk + data[at + len(junk):]


@pytest.mark.slow
@FUZZ
@given(stage=st.sampled_from(STAGES), name=st.sampled_from(FILES), hits=st.lists(damage, min_size=1, max_size=3))
def test_damaged_bytes(base, stage, name, hits):
    with _copy(base) as folder:
        data = (folder / name).read_bytes()
        for kind, where, junk in hits:
            data = _damage(data, kind, where, junk)
        (folder / name).write_bytes(data)
        _check(stage, folder)


#: wrong content of a valid file: what a column (or a header value) becomes
BAD_VALUES = ("strings", "nan", "inf", "huge", "drop", "empty")


def _rewrite_parquet(path: Path, column: str, how: str) -> None:
    """Rewrite a parquet file (schema metadata and page checksums kept) with ``column`` damaged."""
    t = pq.read_table(path)
    meta, n, k = t.schema.metadata, t.num_rows, t.schema.get_field_index(column)
    if how == "drop":
        t = t.remove_column(k)
    elif how == "empty":
        t = t.slice(0, 0)
    else:
        values = {"strings": pa.array([str(v) for v in t[column].to_pylist()]), "nan": pa.array(np.full(n, np.nan)),
                  "inf": pa.array(np.where(np.arange(n) % 2 == 0, np.inf, -np.inf)),
                  "huge": pa.array(np.full(n, 1e300))}[how]
        t = t.set_column(k, column, values)
    pq.write_table(t.replace_schema_metadata(meta), path, write_page_checksum=True)


def _json_value(how: str):
    return {"strings": "x", "nan": float("nan"), "inf": float("inf"), "huge": 1e300, "drop": None,
            "empty": []}[how]


@pytest.mark.slow
@FUZZ
@given(stage=st.sampled_from(STAGES), name=st.sampled_from(FILES), pick=st.integers(0, 10_000),
       how=st.sampled_from(BAD_VALUES))
def test_valid_files_with_wrong_content(base, stage, name, pick, how):
    with _copy(base) as folder:
        path = folder / name
        if name == "header.json":
            h = json.loads(path.read_text())
            key = sorted(h)[pick % len(h)]
            if how == "drop":
                del h[key]
            else:
                h[key] = _json_value(how)
            path.write_text(json.dumps(h))
        else:
            cols = list(read_parquet(path).columns)
            _rewrite_parquet(path, cols[pick % len(cols)], how)
        _check(stage, folder)


def test_the_base_folder_reduces(base):
    """The undamaged folder runs every stage (exit 0 or 1; gtonyk may refuse a 22-s flight with 2)."""
    for stage in STAGES:
        rc, err = _run(stage, base)
        assert rc in (0, 1) or (stage == "gtonyk" and rc == 2 and len(err.splitlines()) == 1), (stage, rc, err)
