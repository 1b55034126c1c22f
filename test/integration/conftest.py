"""Integration-test fixtures: the package's own (quadftc_ros.testing), as a user gets them."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bag_tools, process_audit

from quadftc_ros.testing import ros_graph  # noqa: E402, F401
