"""Test suites -> results, and the metrics the paper reports (solved rate, IQM, bootstrap CIs)."""
