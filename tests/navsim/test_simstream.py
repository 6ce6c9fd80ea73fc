"""The chunked simulation: sensors, CPU1 and the recorder fed a stretch of flight time at
a time give the outputs of the whole run at once, bit for bit, whatever the chunk
length; memory does not grow with the flight's length (slow: a 6-h flight in a child
process); flights longer than the flight model's first buffer (4 h) fly."""

import importlib.util
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from navsim.cpu1 import Cpu1Config, Cpu1Stream, InitialConditions, run_cpu1
from navsim.cpu1.computer import concat_outputs
from navsim.sensors import CHUNK_SAMPLES, SensorErrors, SensorStream, simulate_sensors
from navsim.simulate import simulate
from tapeformat.reader import read_tape
from tests.navsim.test_simulate import PLAN
from tetradcore.assembly.redundancy import SimFailure

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def chunked(tmp_path_factory):
    """The two-run short plan simulated whole (one chunk) and in chunks of 7.3 s and 61 s
    (neither a multiple of a frame, a block or the sensors' 10-min blocks), with tape faults."""
    d = tmp_path_factory.mktemp("chunks")
    plan = d / "short.toml"
    plan.write_text(PLAN)
    out = {}
    for name, chunk_s in (("whole", 1e6), ("c7", 7.3), ("c61", 61.0)):
        res = simulate(str(plan), d / name, seed=5, faults="typical", chunk_s=chunk_s, keep=name != "c61")
        out[name] = (d / name, res)
    return out


@pytest.mark.parametrize("name", ["c7", "c61"])
def test_chunked_tape_and_truth_equal_whole(chunked, name):
    whole, _ = chunked["whole"]
    part, res = chunked[name]
    assert (part / "tape.tap").read_bytes() == (whole / "tape.tap").read_bytes()
    a, b = pq.read_table(whole / "truth.parquet"), pq.read_table(part / "truth.parquet")
    assert a.equals(b) and a.num_rows == res.truth_rows
    qa = json.loads(a.schema.metadata[b"tetrad"])["quality"]
    qb = json.loads(b.schema.metadata[b"tetrad"])["quality"]
    assert qa == qb                                  # true errors, tape faults
    assert sum(qa["tape_faults"].values()) > 0       # the fault stream was exercised


def test_chunked_internals_equal_whole(chunked):
    """Counts and every CPU1 output of the 7.3-s chunks equal the single chunk's."""
    (_, rw), (_, rc) = chunked["whole"], chunked["c7"]
    for iw, ic in zip(rw.internals, rc.internals):
        np.testing.assert_array_equal(iw["sensors"].counts, ic["sensors"].counts)
        for f in ("mode", "lat_rad", "vn_mps", "mat_lb", "gpar10_counts", "apar_sum_counts", "sample_index"):
            np.testing.assert_array_equal(getattr(iw["cpu1"], f), getattr(ic["cpu1"], f))
        assert iw["recording"].slow["gpmax"].tolist() == ic["recording"].slow["gpmax"].tolist()


def test_cpu1_stream_any_cut_equals_run_cpu1(chunked):
    """Cpu1Stream fed uneven stretches (a frame split across feeds, a failure detected
    and excluded on the way) gives run_cpu1's frames bit for bit."""
    _, res = chunked["whole"]
    srec = res.internals[0]["sensors"]
    counts, t = srec.counts[:40_001], srec.t_s[:40_001]
    baro = 30.0 + 0.01 * np.arange(t.size) / 160.0
    init = InitialConditions(0.65, -2.13, 10.0)
    cfg = Cpu1Config(align_s=120.0, accel_lever_m=srec.lever_arms_b_m)
    fail = SimFailure("bias", "gyro", 2, 2e-4, onset_s=20.0)
    whole = run_cpu1(counts, t, srec.calibration, init, cfg, fail, baro_alt_m=baro)
    assert whole.gyro_fail_detected[-1] and whole.excluded_gyro[-1] == 2
    stream = Cpu1Stream(srec.calibration, init, counts.shape[0] - 1, cfg, fail, baro=True)
    cuts = np.cumsum(np.random.default_rng(3).integers(1, 3000, 100))
    cuts = np.unique(np.concatenate([[0], cuts[cuts < counts.shape[0]], [counts.shape[0]]]))
    parts = []
    with ThreadPoolExecutor(max_workers=1) as ex:       # every other stretch's frame loop on a worker
        for j, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
            if j % 2:
                started = stream.feed_start(counts[a:b], baro[a:b], executor=ex)
                with pytest.raises(RuntimeError, match="the last feed's output was not taken"):
                    stream.feed(counts[b:b + 1])
                parts.append(started.wait())
            else:
                parts.append(stream.feed(counts[a:b], baro[a:b]))
    got = concat_outputs(parts)
    assert len(got) == len(whole) == stream.n_frames
    for f in ("mode", "lat_rad", "lon_rad", "alt_m", "vn_mps", "heading_rad", "heading_est_rad", "mat_lb",
              "gpar_counts", "apar10_counts", "gpar_sum_counts", "excluded_gyro", "sample_index", "t_s"):
        np.testing.assert_array_equal(getattr(got, f), getattr(whole, f), err_msg=f)


@pytest.mark.parametrize("stock", [0, 1, 2])
@pytest.mark.parametrize("prefetch,background", [(False, False), (True, False), (True, True)])
def test_sensor_stream_any_cut_equals_whole(chunked, prefetch, background, stock, monkeypatch):
    """SensorStream.take in uneven lengths across its 10-min blocks gives
    simulate_sensors' counts, and leaves the generator where simulate_sensors does,
    with the next block's increments made on the worker threads or not, the generator
    moved past the noise on a background thread or at once, and with 0-2 blocks of
    noise kept from the pass that moves the generator past the noise."""
    from concurrent.futures import ThreadPoolExecutor

    import navsim.sensors as ns

    monkeypatch.setattr(ns, "NOISE_STOCK_BLOCKS", stock)
    _, res = chunked["whole"]
    traj = res.internals[0]["traj"]
    errors = SensorErrors()
    g1, g2 = np.random.default_rng(11), np.random.default_rng(11)
    whole = simulate_sensors(traj, errors, g1)
    with ThreadPoolExecutor(max_workers=1) as ex:
        stream = SensorStream(traj, errors, g2, prefetch=prefetch, background=ex if background else None)
        assert stream.n > CHUNK_SAMPLES              # more than one block
        sizes = [1, 5000, CHUNK_SAMPLES, 12345, 10**9]
        got = [np.zeros((1, 8), np.int64), stream.take(sizes[0])]
        stream.release_rng()                         # rng is past the noise (at once without background)
        assert g1.standard_normal() == g2.standard_normal()
        got = np.concatenate(got + [stream.take(k) for k in sizes[1:]])
    np.testing.assert_array_equal(got, whole.counts)
    assert stream.take(10).shape == (0, 8)
    assert stream._ahead is None                     # nothing started past the last block


def _bench():
    spec = importlib.util.spec_from_file_location("bench_simulate", ROOT / "bench" / "simulate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_CHILD = """
import json, resource, sys
from navsim.simulate import simulate
res = simulate(sys.argv[1], sys.argv[2], seed=2, faults="none")
print(json.dumps({"maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "records": [r.records for r in res.runs], "nav_s": [r.nav_s for r in res.runs]}))
"""


@pytest.mark.slow
def test_six_hour_flight_in_flat_memory(tmp_path):
    """A 6-h flight (past the flight model's 4-h first buffer) simulated in a child process
    peaks within 120 MB of a 1-h flight's peak (the whole-run simulation grew 140 MB per
    flight hour), and its tape decodes: every record, navigation to the end."""
    bench = _bench()
    peaks = {}
    for hours in (1.0, 6.0):
        text, _ = bench.long_plan_text(hours, max_run_hours=12.0)
        plan = tmp_path / f"e{hours:g}.toml"
        plan.write_text(text)
        out = subprocess.run([sys.executable, "-c", _CHILD, str(plan), str(tmp_path / f"o{hours:g}")],
                             capture_output=True, text=True, cwd=ROOT, check=True)
        peaks[hours] = json.loads(out.stdout.strip().splitlines()[-1])
    long = peaks[6.0]
    assert long["nav_s"][0] > 5.5 * 3600
    assert long["maxrss_mb"] - peaks[1.0]["maxrss_mb"] < 120.0, peaks
    tape = read_tape(tmp_path / "o6" / "tape.tap")
    (run,) = tape.runs
    assert len(run) == long["records"][0] and len(run.slow["mtime"]) == len(run)
    assert run.slow["mtime"][-1] > 5.5 * 3600


def test_a_run_longer_than_a_day_is_refused(tmp_path):
    """The flight model's buffer grows past its first 4 h, but a run (alignment and
    flight) never spans more than the time code's 24 h: one clear error."""
    from navsim.plans import PlanError, load_plan
    from navsim.truth import build_trajectory

    plan = tmp_path / "day.toml"
    plan.write_text(PLAN.split("[[runs]]")[0].replace('name = "short"', 'name = "day"') + """
[[legs]]
type = "ground"
duration_s = 90000

[[legs]]
type = "takeoff"
hover_ft = 10

[[legs]]
type = "land"
at = "MOFFETT-A"
duration_s = 20
""")
    with pytest.raises(PlanError, match=r"day.toml: the run \(alignment and flight\) does not end within 24 h"):
        build_trajectory(load_plan(plan), np.random.default_rng(0))
