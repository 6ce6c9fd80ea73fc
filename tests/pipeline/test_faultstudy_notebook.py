"""notebooks/03-failure-study.ipynb executes (nbclient) on a small study and draws its
figures; the committed notebook carries no outputs."""

import json
import os
from pathlib import Path

import ipykernel  # noqa: F401  (the kernel nbclient starts)
import nbclient
import nbformat

from pipeline.faultstudy import run
from tests.support.synthflight import SynthSpec, make_flight

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "notebooks" / "03-failure-study.ipynb"


def test_committed_notebook_is_stripped_and_starts_with_the_study_path():
    nb = json.loads(NOTEBOOK.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(c["outputs"] == [] and c["execution_count"] is None for c in code)
    assert 'STUDY = REPO / "out" / "faultstudy"' in "".join(code[0]["source"])


def test_notebook_executes_on_a_small_study(tmp_path, monkeypatch):
    # the kernel imports this checkout's packages, whatever the installed ones are
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    folder = make_flight(tmp_path / "lab-static", SynthSpec(duration_s=30.0, aircraft="LAB", vib_rate_amp_rad_s=0.0, vib_acc_amp_mps2=0.0))
    run([folder], tmp_path / "study", cases=8, levels=(50.0, 100.0, 300.0, 600.0), isolation=False, trade=False, plots=False)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    first.source = f"STUDY = {str(tmp_path / 'study')!r}\nFOLDER = {str(folder)!r}"
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert [o for o in outputs if o.output_type == "error"] == []
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2                      # the curves and the case frame by frame
    text = "".join(o.get("text", "") for o in outputs)
    assert "stationary; sensor gyro; 4 levels" in text and "50 % first-frame level" in text
    html = "".join(o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {}))
    assert "frame1" in html and "sum_counts" in html and "never" in html
