"""diagrams/ shows the Diagram the code builds: regenerate with `conav diagram` after a change."""

from pathlib import Path

from conav_drake.diagram import CoNavDiagramConfig, graphviz_string

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


def test_committed_graphviz_matches_the_code():
    committed = (DIAGRAMS / "conav_diagram.dot").read_text()
    assert committed == graphviz_string(CoNavDiagramConfig()), "diagrams/ is stale: run `conav diagram`"


def test_the_renderings_show_the_committed_graph():
    """The SVG has the .dot's systems and connections; the PNG is the same drawing's size (Graphviz
    renders PNG at 96 dpi, SVG in 72 dpi points). Graphviz itself is not needed to check this."""
    import collections
    import html
    import re
    import struct

    dot = (DIAGRAMS / "conav_diagram.dot").read_text()
    svg = html.unescape((DIAGRAMS / "conav_diagram.svg").read_text())

    def pairs(edges):
        return collections.Counter((source, target) for source, target in edges)

    dot_edges = pairs(re.findall(r"^(s\d+):\S+ -> (s\d+):\S+$", dot, flags=re.M))
    svg_edges = pairs(re.findall(r"<title>(s\d+):\w+->(s\d+):\w+</title>", svg))
    assert dot_edges and svg_edges == dot_edges
    assert set(re.findall(r"^(s\d+) \[", dot, flags=re.M)) == set(re.findall(r"<title>(s\d+)</title>", svg))
    for name in re.findall(r"name=(\w+)", dot):
        assert f"name={name}" in svg, name

    width_pt, height_pt = (float(v) for v in re.search(r'<svg width="([\d.]+)pt" height="([\d.]+)pt"', svg).groups())
    header = (DIAGRAMS / "conav_diagram.png").read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    width_px, height_px = struct.unpack(">II", header[16:24])
    assert abs(width_px - width_pt * 96 / 72) <= 2 and abs(height_px - height_pt * 96 / 72) <= 2


def test_conav_diagram_writes_the_committed_graph(tmp_path):
    import shutil

    from conav_drake.cli import main

    assert main(["diagram", "--out", str(tmp_path), "--name", "regenerated"]) == 0
    assert (tmp_path / "regenerated.dot").read_text() == (DIAGRAMS / "conav_diagram.dot").read_text()
    if shutil.which("dot"):  # the renderings need Graphviz (CI installs no system packages)
        assert (tmp_path / "regenerated.svg").stat().st_size > 10_000
        assert (tmp_path / "regenerated.png").stat().st_size > 10_000
