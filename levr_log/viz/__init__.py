"""Seeing the data: a Rerun recording of a session (`levr view`, `viz.view`) and an HTML report
(`levr report`, `viz.report`). Nothing is imported here: `viz.geometry` and `viz.images` also serve
export and must not load rerun."""
