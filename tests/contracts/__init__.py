"""Contract tests: the paper's losses, weights and constants, pinned (issue 11, item 1)."""
