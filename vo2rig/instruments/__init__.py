"""Bench instruments over VISA: the `visa` driver and the LAN-instrument emulator.

`dialects` holds the SCPI command tables per model family, `config` the
driver's options (roles, resources, integration times), `driver` the driver
itself (pyvisa, imported when it opens). The emulator is three layers:
`device` (the instruments' state, backed by a Driver's physics), `scpi` (the
SCPI command parser in front of a device) and `transport` (raw TCP sockets,
one port per instrument, and the link faults).
"""
