"""notebooks/01-explore-a-flight.ipynb executes (nbclient) on a small flight folder and
draws its figures; the committed notebook carries no outputs."""

import json
from pathlib import Path

import pytest

from _synthflight import SynthSpec, make_flight

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "01-explore-a-flight.ipynb"


def test_committed_notebook_is_stripped_and_starts_with_the_flight_path():
    nb = json.loads(NOTEBOOK.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(c["outputs"] == [] and c["execution_count"] is None for c in code)
    assert "".join(code[0]["source"]).startswith('FLIGHT = "../out/triangle"')


def test_notebook_executes_and_draws_the_figures(tmp_path):
    folder = make_flight(tmp_path / "flight", SynthSpec(duration_s=30.0))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    first.source = f"FLIGHT = {str(folder)!r}"
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert errors == []
    images = [c.source.splitlines()[0] for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})]
    # gyro, accelerometer, parity and spectrum figures
    assert len(images) == 4
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "SYNTH-1 run 1 | aircraft: UH-1H" in text
    assert "1200 frames, 25 ms apart, 0 across lost records" in text
    tables = [o["data"]["text/html"] for c in nb.cells if c.cell_type == "code" for o in c.outputs if "text/html" in o.get("data", {})]
    assert any("gsum1_counts" in t for t in tables) and any("gpmax_counts" in t for t in tables)
    assert any("2/rev" in t for t in tables)
