"""Benchmarks (``make bench``): each ``bench_*.py`` module has ``main()`` that prints its figures.

Speed claims live here, not in tests. The machine is shared and noisy, so every figure is a median over
repeats and is compared with a baseline measured in the same run.
"""
