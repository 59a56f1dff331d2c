"""diagrams/ shows the Diagram the code builds: regenerate with `conav diagram` after a change."""

from pathlib import Path

from conav_drake.diagram import CoNavDiagramConfig, graphviz_string

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


def test_committed_graphviz_matches_the_code():
    committed = (DIAGRAMS / "conav_diagram.dot").read_text()
    assert committed == graphviz_string(CoNavDiagramConfig()), "diagrams/ is stale: run `conav diagram`"


def test_renderings_are_there():
    for suffix in ("svg", "png"):
        assert (DIAGRAMS / f"conav_diagram.{suffix}").stat().st_size > 10_000
