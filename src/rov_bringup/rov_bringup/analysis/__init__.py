"""Analysis of recorded runs: ``rov-analyze`` (metrics, report, figures).

Everything is computed from the bags alone (topics and the ``rov_run``
metadata record, docs/architecture.md), so a bag from another machine or a
real vehicle is analysed the same way. See docs/analysis.md.
"""
