"""The ROS 2 tests need the [ros] extra (``make test`` installs it); without it they are skipped, saying so.
Each process test runs on a ROS_DOMAIN_ID of its own, drawn at random, discovery kept on this host."""

import pytest

pytest.importorskip("rclpy", reason="the ROS 2 tests need the [ros] extra: pip install -e '.[test,ros]'")
