"""Tools that exercise the on-robot code from outside: the point-robot planner harness,
the decoder fuzzer, hostile network nodes and the planner / allocation benchmarks.

None of this runs on a robot; it lives beside the mission layer that drives it.
"""
