"""The flight report: one self-contained report.html per folder, checked in a real browser.

The browser test opens the page in headless Chromium (Debian's ``chromium``) and checks
there are no console errors, no network request, every ``<img>`` decoded and every Bokeh
figure rendered; it saves a screenshot in its tmp dir.  Without Chromium it skips with a
one-line reason, unless ``TETRAD_REQUIRE_BROWSER=1`` (CI), where it fails.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline import cli, dmetoo, gtonyk, report, yprgrf

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def folder(simulated_flight, tmp_path_factory):
    """The short simulated helicopter flight with DMETOO, GTONYK (dme and truth) and YPRGRF run."""
    d = tmp_path_factory.mktemp("report") / "heli"
    shutil.copytree(simulated_flight("heli"), d)
    dmetoo.run(d)
    gtonyk.run(d, every_s=10.0)
    yprgrf.run(d)
    return d


# --- the same bytes for the same folder ------------------------------------------------------

def test_the_same_folder_gives_the_same_page_bytes(folder):
    """Bokeh draws the page's ids per process (a model counter, uuid4s): the page names them
    by its content, so a second page in the same process (the counter moved on) is the same."""
    first = report.run(folder).html.read_bytes()
    second = report.run(folder).html.read_bytes()
    assert first == second
    page = first.decode()
    ids = list(dict.fromkeys(re.findall(r'"id":"(p\d+)"', page)))       # in order of first appearance
    assert ids == [f"p{1000 + i}" for i in range(len(ids))] and len(ids) > 100
    root = re.search(r'<div id="([0-9a-f-]{36})" data-root-id="(p\d+)"', page)
    assert root and f'"roots":{{"{root[2]}":"{root[1]}"}}' in page and root[1][0].isalpha()
    assert '"nonselection_glyph":{' not in page and '"muted_glyph":{' not in page   # BokehJS's "auto"


def test_the_time_series_drawn_ahead_give_the_same_page(folder, tmp_path):
    """``tetrad run`` draws the interactive part ahead (report.prepare) and hands it to run:
    the same bytes as run alone; a part drawn from inputs since rewritten, for another
    folder or another max_points is drawn again, never used."""
    alone = report.run(folder, argv=["report", "x"]).html.read_bytes()
    ahead = report.prepare(folder)
    assert ahead.html.count(report._BEFORE) == ahead.html.count(report._AFTER) == 1
    assert {name for name, _, _ in ahead.made_from} == set(report.SERIES_INPUTS) - {"truth.parquet"} | (
        {"truth.parquet"} if (folder / "truth.parquet").exists() else set())
    assert report.run(folder, argv=["report", "x"], series=ahead).html.read_bytes() == alone

    def tampered():
        new = report.prepare(folder)
        return report.SeriesPage(**{**new.__dict__, "html": new.html.replace("Bokeh", "B0keh")})

    stale = tampered()
    assert b"B0keh" in report.run(folder, series=stale).html.read_bytes()          # used as given
    os.utime(folder / "residuals.parquet")                 # rewritten since: drawn again
    assert report.run(folder, argv=["report", "x"], series=stale).html.read_bytes() == alone
    other = tmp_path / "other"
    shutil.copytree(folder, other)
    assert b"B0keh" not in report.run(other, series=tampered()).html.read_bytes()
    assert b"B0keh" not in report.run(folder, max_points=500, series=tampered()).html.read_bytes()
    report.run(folder)


def test_the_chain_draws_ahead_what_prepare_reads():
    from pipeline import chain

    assert chain.BY_NAME["report"].ahead == report.SERIES_INPUTS


def test_a_channel_not_tuned_is_said_so():
    """A laboratory run's header: DME channels of code 0 have no frequency and no station."""
    html = report._header_html({"dme_channels": [{"channel": 1, "freq_code": 0, "freq_mhz": None, "station": None},
                                                 {"channel": 2, "freq_code": 17, "freq_mhz": 979.0, "station": None},
                                                 {"channel": 3, "freq_code": 40, "freq_mhz": 1002.0,
                                                  "station": "SAU"}]})
    assert "<td>DME channel 1</td><td>not tuned</td>" in html.replace("\n", "")
    assert ">979.00 MHz<" in html and ">1002.00 MHz SAU<" in html and "None" not in html


def test_stable_ids_depend_on_the_content_only():
    a = """<div id="c5bf9aad-9203-43df-aad6-375c558cbc46" data-root-id="p2427"></div>
{"df536aa7-1270-4610-8c11-a6be392155bc":{"roots":[{"id":"p2427","x":{"id":"p2399"}},{"id":"p2399"}]}}
<script>get('c5bf9aad-9203-43df-aad6-375c558cbc46'); v = "p1"</script>"""
    b = (a.replace("c5bf9aad-9203-43df-aad6-375c558cbc46", "ab4dbf0e-795f-4dc9-bd3f-762960372deb")
          .replace("df536aa7-1270-4610-8c11-a6be392155bc", "55a25bdc-420a-40b6-abdf-b92a4234a9f5")
          .replace("p2427", "p1336").replace("p2399", "p1200"))
    sa, sb = report.stable_ids(a), report.stable_ids(b)
    assert sa == sb and report.stable_ids(sa) == sa
    assert '"id":"p1000","x":{"id":"p1001"}},{"id":"p1001"}' in sa and 'data-root-id="p1000"' in sa
    assert 'v = "p1"' in sa                                 # not a model's id: left alone
    root = re.search(r'<div id="([0-9a-f-]{36})"', sa)[1]
    assert f"get('{root}')" in sa and root[0].isalpha() and root[14] == "4"
    assert report.stable_ids(a.replace("p2399", "p2398", 1)) != sa.replace("p1001", "p1000", 1)
    other = report.stable_ids(a.replace("roots", "ROOTS"))  # another content: other uuids
    assert re.search(r'<div id="([0-9a-f-]{36})"', other)[1] != root


# --- decimation ---------------------------------------------------------------------------

def test_decimation_keeps_the_envelope_and_the_spikes():
    rng = np.random.default_rng(5)
    t = np.arange(100_000) * 0.025
    y = np.sin(2 * np.pi * 10.5 * t) + 0.01 * rng.standard_normal(t.size)   # a 40-Hz rotor line
    y[12_345] = 7.0                                                          # a one-sample spike
    y[54_321] = -9.0
    y[777] = np.nan
    td, yd = report.decimate_minmax(t, y, 3000)
    assert td.size <= 3000 and np.all(np.diff(td) > 0)
    assert yd.max() == 7.0 and yd.min() == -9.0 and np.isfinite(yd).all()
    # every bucket keeps its extremes: the envelope is the signal's (+-1), not an alias
    assert np.sort(yd)[20] < -0.98 and np.sort(yd)[-20] > 0.98
    short_t, short_y = report.decimate_minmax(t[:50], y[:50], 3000)
    assert short_t.size == 50 and np.array_equal(short_y, y[:50])


# --- the page -----------------------------------------------------------------------------

def test_report_embeds_every_plot_and_needs_no_network(folder):
    res = report.run(folder, argv=[str(folder)])
    page = res.html.read_text(encoding="utf-8")
    pngs = sorted(p.name for p in (folder / "plots").glob("*.png"))
    assert pngs and res.images == pngs
    assert page.count('<img src="data:image/png;base64,') == len(pngs)
    assert not re.search(r'<(script|link|img)[^>]+(src|href)="(https?:)?//', page)   # nothing fetched
    assert "Bokeh" in page and res.plots == 5 and {"vn_mps", "alt_m", "heading_deg", "residuals"} <= set(res.series)
    for text in ("TEST-HELI", "Decode quality", "Navigation performance", "DMETOO", "GTONYK", "tiltdrift.json"):
        assert text in page, text
    assert res.exit_code == 0 and res.stdout == f"wrote {folder / 'report.html'}\n"


def test_a_missing_product_is_named_and_degrades(folder, tmp_path, capsys):
    d = tmp_path / "partial"
    d.mkdir()
    for name in ("state.parquet", "header.json"):
        shutil.copy(folder / name, d / name)
    assert cli.main(["report", str(d)]) == 1
    out, err = capsys.readouterr()
    assert out == f"wrote {d / 'report.html'}\n"
    assert f"report: {d / 'residuals.parquet'}: not found, the page leaves out DMETOO's position errors\n" in err
    assert "not in this folder: " in (d / "report.html").read_text(encoding="utf-8")


def test_a_laboratory_run_has_no_dme_products_to_miss(folder, tmp_path):
    import json

    d = tmp_path / "lab"
    shutil.copytree(folder, d)
    for name in report.DME_PRODUCTS:
        (d / name).unlink()
    assert report.run(d).missing == list(report.DME_PRODUCTS)          # a flight: missing
    header = json.loads((d / "header.json").read_text())
    (d / "header.json").write_text(json.dumps({**header, "aircraft": "LAB"}))
    res = report.run(d)
    assert res.missing == [] and res.exit_code == 0 and res.stderr == ""
    assert "<p>a laboratory run: no DME, no DMETOO</p>" in res.html.read_text(encoding="utf-8")


def test_no_state_is_one_line_exit_2(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (f"tetrad report: {tmp_path / 'state.parquet'}: no such file "
                                       "(run 'tetrad fltst' first)\n")


# --- in a real browser --------------------------------------------------------------------

def _browser_or_skip():
    reason = None
    if not Path(CHROMIUM).exists():
        reason = f"no Chromium at {CHROMIUM} (apt-get install -y chromium)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            reason = "playwright is not installed (pip install playwright)"
    if reason:
        if os.environ.get("TETRAD_REQUIRE_BROWSER") == "1":
            pytest.fail(f"browser test required (TETRAD_REQUIRE_BROWSER=1): {reason}")
        pytest.skip(reason)


@pytest.mark.slow
def test_report_in_headless_chromium(folder, tmp_path):
    _browser_or_skip()
    from playwright.sync_api import sync_playwright

    res = report.run(folder)
    errors, requests = [], []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(res.html.as_uri())
            page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=30_000)
            page.locator(".bk-Canvas").nth(res.plots - 1).wait_for(timeout=30_000)   # every figure laid out
            images = page.evaluate("() => Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])")
            figures = page.locator(".bk-Figure").count()
            canvases = page.evaluate("() => Bokeh.documents[0].roots().length")
            page.locator("h2", has_text="Time series").scroll_into_view_if_needed()
            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot))
        finally:
            browser.close()
    assert errors == []
    assert [u for u in requests if not u.startswith("data:")] == [res.html.as_uri()]   # no network
    assert sorted(alt for alt, *_ in images) == res.images
    assert all(done and width > 0 for _, done, width in images), images
    assert figures == res.plots and canvases == 1
    assert shot.stat().st_size > 20_000
