"""Integration-test fixtures: real node processes over DDS on an isolated domain."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from graph_fixture import RosGraph  # noqa: E402


@pytest.fixture
def ros_graph(tmp_path):
    """A RosGraph whose processes are all stopped at teardown, pass or fail."""
    graph = RosGraph(tmp_path)
    try:
        yield graph
    finally:
        graph.close()
