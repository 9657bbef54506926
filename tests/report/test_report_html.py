"""``report.html``: self-contained (every figure embedded, no external file but the run logs it links),
the same content as ``report.md``, every text escaped, a per-run index; and rendered by headless
Chromium into a screenshot that shows the figures.

Chromium: ``.ci/run`` and the README's test command install the distribution's package (``apt-get
install chromium``) when it is missing; the rendering test skips only when no Chromium binary exists.
"""

from __future__ import annotations

import base64
import html
import re
import shutil
import subprocess
from html.parser import HTMLParser
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
WINDOW = (1400, 2400)  # width, height (CSS pixels; the screenshot has exactly this size)


class _Page(HTMLParser):
    """The tags the tests look at: images, links, scripts, external resources, table rows, captions."""

    def __init__(self) -> None:
        super().__init__()
        self.imgs: list[dict[str, str]] = []
        self.hrefs: list[str] = []
        self.tags: list[str] = []
        self.captions: list[str] = []
        self._in_caption = False

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        self.tags.append(tag)
        if tag == "img":
            self.imgs.append(a)
        if tag == "a":
            self.hrefs.append(a.get("href", ""))
        if tag == "figcaption":
            self._in_caption = True
            self.captions.append("")

    def handle_endtag(self, tag):
        if tag == "figcaption":
            self._in_caption = False

    def handle_data(self, data):
        if self._in_caption:
            self.captions[-1] += data


@pytest.fixture(scope="module")
def report(two_profiles):
    """The shared folder's report (tests/report/conftest.py): ``(out, ids, report.md, report.html, parsed)``."""
    out, ids, *_, md, text = two_profiles
    page = _Page()
    page.feed(text)
    return out, ids, md, text, page


def test_html_is_self_contained_and_embeds_every_figure(report):
    out, _, md, text, page = report
    referenced = re.findall(r"\]\(figures/([^)]+\.png)\)", md)
    # 2 comparisons, 2 manoeuvres x 3 estimators of r.m.s. bars, 8 time courses (2 manoeuvres x 2 cases x 2
    # profiles), 12 warning figures (3 kinds x 2 manoeuvres x 2 profiles), the first screen's trade-off per
    # profile (issue 21), each once
    assert len(referenced) == len(set(referenced)) == 2 + 6 + 8 + 12 + 2
    assert len(page.imgs) == len(referenced)
    decoded = []
    for img in page.imgs:
        src = img["src"]
        assert src.startswith("data:image/png;base64,")
        decoded.append(base64.b64decode(src.split(",", 1)[1], validate=True))
    # the embedded PNGs are exactly the figures report.md shows (same bytes, same order)
    assert decoded == [(out / "figures" / n).read_bytes() for n in referenced]
    # nothing else to fetch: no script, stylesheet link, frame or remote URL
    assert not {"script", "link", "iframe", "object", "embed"} & set(page.tags)
    assert "http://" not in text and "https://" not in text and 'src="figures/' not in text


def test_html_says_what_report_md_says_and_escapes_text(report):
    _, _, md, text, page = report
    headings = re.findall(r"^## (.+)$", md, flags=re.M)
    for heading in headings:
        plain = heading.replace("`", "")
        assert html.escape(plain, quote=False) in re.sub(r"</?code>", "", text), heading
    # the contents, right after the title, link every section
    assert [h for h in page.hrefs if h.startswith("#")] == [f"#s{i + 1}" for i in range(len(headings))]
    assert len(headings) == 8 and text.index("<nav>") < text.index("<h2")
    assert (
        text.count("<table") == len(re.findall(r"^\|(?:---\|)+$", md, flags=re.M)) == 9
    )  # every table of report.md: the first screen's per profile, compared, rollovers, best point, θ, the
    # ceiling, IMU, runs
    # a run's error message and the title are text, never markup
    assert "<script>" not in text and "&lt;script&gt;alert(" in text and "&amp; more" in text
    assert "<title>HTML &lt;test&gt;</title>" in text
    # both sensor profiles, and every figure caption names its profile
    assert page.captions and all("ideal" in c or "realistic" in c for c in page.captions)
    for prof in ("ideal", "realistic"):
        assert any(c.startswith("Warning lead time") and f"{prof} sensors" in c for c in page.captions)
    assert sum(c.startswith("Estimators compared") for c in page.captions) == 2  # spiral, lane change


def test_html_run_index_links_each_log(report):
    out, ids, _, text, page = report
    logs = [h for h in page.hrefs if not h.startswith("#")]
    assert logs == [f"runs/{rid}.mcap" for rid in ids[1:]]  # table order; the run without a log has no link
    assert all((out / h).is_file() for h in logs)
    index = text.split(">Runs</h2>")[1]
    rows = index.split("<tbody>")[1].split("</tbody>")[0].count("<tr>")
    assert rows == len(ids)  # one row per run
    # the rolled-over run's events and its errors are in its row
    row = index.split('href="runs/dlc-upward-100-realistic.mcap">MCAP</a></td>')[1].split("</tr>")[0]
    assert "<td>8.00</td>" in row and "<td>8.50</td>" in row and "two_wheeling_start 8.20" in row
    heads = index.split("<thead>")[1].split("</thead>")[0]
    for h in ("r.m.s. kamnik2003 LLT_A", "r.m.s. kamnik2003 LLT_B", "r.m.s. lowpass_ay LLT_B", "sensors"):
        assert f"<th>{h}</th>" in heads
    assert "<th>log (runs/&lt;run_id&gt;.mcap)</th>" in heads
    first = index.split("<tbody>")[1].split("</tr>")[0]  # the run without a log file: no link
    assert f"<td>{ids[0]}</td>" in first and "<td>–</td>" in first and "<a " not in first


def _chromium() -> str | None:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def test_chromium_renders_the_report_with_its_figures(report, tmp_path):
    import matplotlib.image as mpimg

    exe = _chromium()
    if exe is None:
        pytest.skip(
            "no Chromium binary on PATH (looked for " + ", ".join(CHROMIUM_NAMES) + "); .ci/run installs it with "
            "apt-get install chromium"
        )
    out = report[0]
    shot = tmp_path / "shot.png"
    cmd = [
        exe,
        "--headless",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--screenshot={shot}",
        (out / "report.html").as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    img = mpimg.imread(BytesIO(shot.read_bytes()), format="png")
    assert img.shape[:2] == (WINDOW[1], WINDOW[0])
    rgb = np.round(img[..., :3] * 255).astype(np.int64)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    # not blank (a blank page is one colour; the smoke report's first screen has 730). Text alone has
    # hundreds of anti-aliasing shades too, so this does not show that the figures decoded: the next does.
    assert np.unique(packed).size > 300

    def pixels_near(colour, tol=12):
        return int((np.abs(rgb - np.asarray(colour)).max(axis=-1) <= tol).sum())

    # the estimator-comparison figure sits on the first screen: its ideal (tab:blue) and realistic
    # (tab:orange) bars are only there if the embedded PNG decoded (a broken image is an icon)
    assert pixels_near((31, 119, 180)) > 5000 and pixels_near((255, 127, 14)) > 5000
    assert pixels_near((255, 255, 255), 0) > 0.3 * packed.size  # and the page's white background


def test_ci_and_readme_install_chromium_with_the_same_command():
    root = Path(__file__).resolve().parents[2]
    ci = [
        ln for ln in (root / ".ci" / "run").read_text().splitlines() if ln and not ln.startswith(("#", "set ", "cd "))
    ]
    setup = (root / "README.md").read_text().split("## Set-up", 1)[1].split("```")[1].strip().splitlines()
    assert ci == [setup[1]]  # the README's test command, exactly
    assert ci[0].startswith("(command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium")


FIRST_SCREEN = (1400, 1000)  # issue 21: the report's first screen, in CSS pixels

_MEASURE = """<script>
window.addEventListener("load", () => {
  const boxes = [...document.querySelectorAll(".glance, .glance-head")].map((e) => e.getBoundingClientRect());
  const out = {
    n: boxes.length,
    bottom: Math.max(...boxes.map((b) => b.bottom + window.scrollY)),
    right: Math.max(...boxes.map((b) => b.right)),
    width: document.documentElement.scrollWidth,
    tables: Math.max(...[...document.querySelectorAll("table")].map((t) => t.getBoundingClientRect().right)),
    images: [...document.querySelectorAll(".glance img")].map((i) => i.naturalWidth > 0 && i.height > 0),
  };
  document.body.setAttribute("data-measured", JSON.stringify(out));
});
</script>"""


def test_the_first_screen_answers_the_question_and_fits_1400_by_1000(report, tmp_path):
    """Issue 21: at the top of the report, per sensor profile, every estimator's r.m.s. (LLT_A, LLT_B) and
    its warning at the nuisance budget in one table, the best of each column marked, and one lead-versus-
    nuisance figure; the whole of it inside a 1400 x 1000 browser window (headless Chromium measures it)."""
    import json

    out = report[0]
    md = (out / "report.md").read_text()
    assert md.index("## At a glance") < md.index("## Estimators compared")
    glance = md[md.index("## At a glance") : md.index("## Estimators compared")]
    for heading in (
        "r.m.s. LLT_A",
        "r.m.s. LLT_B",
        "runs warned",
        "median lead (s)",
        "min lead (s)",
        "nuisance alarms",
    ):
        assert heading in glance
    assert "★" in glance and glance.count("Lead against nuisance alarms") >= 2  # a figure per profile
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium binary on PATH (looked for " + ", ".join(CHROMIUM_NAMES) + ")")
    page = (out / "report.html").read_text().replace("</body>", _MEASURE + "</body>")
    probe = tmp_path / "probe.html"
    probe.write_text(page)
    cmd = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
        f"--window-size={FIRST_SCREEN[0]},{FIRST_SCREEN[1]}",
        "--virtual-time-budget=5000",
        "--dump-dom",
        probe.as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = re.search(r'data-measured="([^"]*)"', proc.stdout)
    assert m, proc.stdout[-2000:]
    got = json.loads(html.unescape(m.group(1)))
    assert got["n"] >= 4 and all(got["images"]), got  # two profiles: a heading and a table + figure row each
    assert got["bottom"] <= FIRST_SCREEN[1] and got["right"] <= FIRST_SCREEN[0], got
    # every table of the page fits the window's width (a wide one scrolls inside its own box)
    assert got["width"] <= FIRST_SCREEN[0] and got["tables"] <= FIRST_SCREEN[0], got
