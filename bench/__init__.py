"""Benchmarks: each measures a thing and its floor side by side in one run and reports the ratio.

``neuroctl bench`` (``bench.suite``) runs them all; the older scripts here run one each.  The
package installs as ``neuroctl.bench`` so that the command works from a wheel too.
"""
