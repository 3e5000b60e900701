"""Scenario suites: batches of seeded episodes, their metrics (SR, SPL, % Grasped, % Inserted)
and reports. Pure Python in this package except the runner, which starts simulator processes."""
