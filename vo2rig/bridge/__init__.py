"""The firmware bridge: the wire protocol to the DAQ board, its emulator and the serial driver.

`protocol` is the pure codec (framing, CRC, message layouts), `channels` the
board's channel scaling, `core` the board's protocol state machine (the same
one the C firmware runs), `emulator` serves that state machine on a
pseudo-terminal, and `serial_driver` is the host side implementing the
`vo2rig.drivers.base.Driver` interface. The specification is
`firmware_bridge/PROTOCOL.md`.
"""
