"""Deflection control: run-time laws, the paper's and synthesised controllers, analysis.

The loop needs only `vo2rig.control.factory.make_law(name, cfg, dt_s)` and
`vo2rig.control.config.CONTROLLER_NAMES`; design, synthesis and robustness
analysis (python-control, slycot) live in `synthesis`, `analysis` and `models`
and are imported by `vo2rig design` only. This package file imports nothing,
so loading a rig config (which needs `control.config`) stays cheap for the
command-line clients.
"""
