"""notebooks/01-explore-a-flight.ipynb executes (nbclient) on a small flight folder and
draws its figures; the committed notebook carries no outputs."""

import json
from pathlib import Path

import ipykernel  # noqa: F401  (the kernel nbclient starts; all three are in the test extra)
import nbclient
import nbformat
import pytest

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "01-explore-a-flight.ipynb"


def test_committed_notebook_is_stripped_and_starts_with_the_flight_path():
    nb = json.loads(NOTEBOOK.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(c["outputs"] == [] and c["execution_count"] is None for c in code)
    assert 'FLIGHT = REPO / "out" / "triangle"' in "".join(code[0]["source"])


@pytest.mark.slow
def test_notebook_executes_and_draws_the_figures(simulated_flight):
    """On a small simulated flight whose tape has the typical faults (a lost record,
    repaired words and raw-sum spikes), so every section has something to show."""
    folder = simulated_flight("heli", faults="typical")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    first.source = f"FLIGHT = {str(folder)!r}"
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert [o for o in outputs if o.output_type == "error"] == []
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 4          # gyro, accelerometer, parity and spectrum figures
    text = "".join(o.get("text", "") for o in outputs)
    assert "TEST-HELI run 1 | aircraft: UH-1H" in text
    import re

    # the walk through the tape quality: frame spacing, and the lost-record gaps, whose
    # number depends on the fault draw; the two counts agree
    across = re.search(r"25 ms apart, (\d+) across lost records", text)
    gaps = re.search(r"gaps: (\d+)", text)
    assert across and gaps and across.group(1) == gaps.group(1)
    html = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert any("gsum1_counts" in t for t in html) and any("lat_deg" in t for t in html) and any("q_block_gap" in t for t in html)
    assert any("2/rev" in t for t in html)


def test_importing_every_stage_keeps_inline_plots_in_a_notebook():
    """The library never switches matplotlib's backend (the commands choose Agg for
    themselves): after importing every stage a notebook's inline figure still renders."""
    code = ("%matplotlib inline\n"
            "import matplotlib\n"
            "from pipeline import dmetoo, faultstudy, fltst, foorea, gtonyk, llplot, mygraf, quicklook, yprgrf\n"
            "from pipeline.commands import dmetoo as c1, foorea as c2, mygraf as c3, yprgrf as c4\n"
            "import matplotlib.pyplot as plt\n"
            "print(matplotlib.get_backend())\n"
            "plt.plot([0, 1], [1, 0]); plt.show()\n")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = nb.cells[0].outputs
    assert [o for o in outputs if o.output_type == "error"] == []
    assert "inline" in "".join(o.get("text", "") for o in outputs).lower()
    assert any("image/png" in o.get("data", {}) for o in outputs)


@pytest.mark.parametrize("where", ["notebooks", "docs", "."])
def test_the_flight_folder_is_found_from_the_repository_not_the_working_folder(where):
    root = NOTEBOOK.parents[1]
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    nb.cells = [first, nbformat.v4.new_code_cell("print(FLIGHT)")]
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(root / where)}}).execute()
    assert nb.cells[1].outputs[0]["text"].strip() == str(root / "out" / "triangle")
