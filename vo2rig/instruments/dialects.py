"""SCPI dialects: the commands of one model family, as a table of templates.

A dialect says how to select a measurement function, set its integration
time (NPLC), fix its range (autorange off) and autozero, trigger one reading
and fetch it, and, for a source, how to source a current with a voltage
limit and switch the output. The driver (`vo2rig.instruments.driver`) and
the emulator (`vo2rig.instruments.scpi`) read the same tables, so the
emulated instruments answer exactly the commands the driver sends.

Functions are named by the driver's own keys: `res` (2-wire ohms), `fres`
(4-wire ohms), `volt` (DC volts), `temp` (RTD temperature, degrees C) and
`curr` (DC current: a source-measure unit reading back what it sources).
Templates take `{f}` (the dialect's function name), `{nplc}`, `{range}`,
`{value}` and `{compliance}`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

FUNCTIONS = ("res", "fres", "volt", "temp", "curr")

# A reading of 9.9E37 is SCPI's "overload" (the input is beyond the fixed range).
OVERLOAD = 9.9e37


@dataclass(frozen=True)
class Dialect:
    name: str
    description: str
    # *IDN? must contain one of these (case-insensitive); empty: any identity is accepted
    idn: tuple[str, ...]
    # what this emulated model answers to *IDN?
    identity: str
    functions: dict[str, str]  # driver key -> the dialect's function name (no key: unsupported)
    select: str  # selects the function {f}
    nplc: str
    range: str
    autorange_off: str
    autozero: tuple[str, str]  # (off, on)
    trigger_setup: tuple[str, ...]  # one reading per trigger, triggered at once
    init: str = ":INIT"
    fetch: str = ":FETC?"
    read: str = ":READ?"
    error_query: str = ":SYST:ERR?"
    # the RTD conversion, after selecting `temp` (4-wire Pt100, alpha 0.00385)
    temp_setup: tuple[str, ...] = ()
    four_wire_setup: tuple[str, ...] = ()  # after selecting `fres` (an SMU's remote sense)
    # sourcing (empty `source_setup`: the model cannot source)
    source_setup: tuple[str, ...] = ()
    compliance_query: str = ""
    level: str = ""
    output_on: str = ""
    output_off: str = ""
    output_query: str = ""
    # "1" while the source is at its compliance voltage (drives less than its level); empty:
    # the model does not say
    compliance_trip_query: str = ""
    # an SMU reads back its source and measures alongside it: the reply's elements
    elements: str = ""  # template with {f}: the elements of the reply (FORM:ELEM)
    element_order: tuple[str, ...] = ()  # the order the instrument sends its elements in
    setup: tuple[str, ...] = field(default=())  # after *RST and *CLS, before anything else

    @property
    def can_source(self) -> bool:
        return bool(self.source_setup)


_KEITHLEY_FUNCS = {"res": "RES", "fres": "FRES", "volt": "VOLT:DC", "temp": "TEMP"}

KEITHLEY_2400 = Dialect(
    name="keithley-2400",
    description="Keithley 2400-series SourceMeter (2400, 2401, 2410, 2420, 2440)",
    idn=("MODEL 24",),
    identity="KEITHLEY INSTRUMENTS INC.,MODEL 2400,4096001,C32   Oct  4 2010 14:20:11/A02  /S/K",
    # the SMU measures with its own source: resistance is V/I (manual ohms), 4-wire with sense
    functions={"res": "RES", "fres": "RES", "volt": "VOLT", "curr": "CURR"},
    select=':SENS:FUNC "{f}"',
    nplc=":SENS:{f}:NPLC {nplc}",
    range=":SENS:{f}:RANG {range}",
    autorange_off=":SENS:{f}:RANG:AUTO OFF",
    autozero=(":SYST:AZER:STAT OFF", ":SYST:AZER:STAT ON"),
    trigger_setup=(":ARM:SOUR IMM", ":ARM:COUN 1", ":TRIG:SOUR IMM", ":TRIG:COUN 1"),
    four_wire_setup=(":SYST:RSEN ON",),
    setup=(":SENS:FUNC:CONC ON", ":SENS:RES:MODE MAN"),
    source_setup=(":SOUR:FUNC CURR", ":SOUR:CURR:MODE FIX", ":SOUR:CURR:RANG {range}",
                  ":SOUR:CURR:LEV 0", ":SENS:VOLT:PROT {compliance}"),
    compliance_query=":SENS:VOLT:PROT?",
    level=":SOUR:CURR:LEV {value:.6E}",
    output_on=":OUTP ON",
    output_off=":OUTP OFF",
    output_query=":OUTP?",
    compliance_trip_query=":SENS:VOLT:PROT:TRIP?",
    elements=":FORM:ELEM {f}",
    element_order=("VOLT", "CURR", "RES"),
)

KEITHLEY_2000 = Dialect(
    name="keithley-2000",
    description="Keithley 2000 6.5-digit DMM (and the 2010, 2001 families' common subset)",
    idn=("MODEL 2000", "MODEL 2010", "MODEL 2001"),
    identity="KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20 /A02",
    functions=_KEITHLEY_FUNCS,
    select=":SENS:FUNC '{f}'",
    nplc=":SENS:{f}:NPLC {nplc}",
    range=":SENS:{f}:RANG {range}",
    autorange_off=":SENS:{f}:RANG:AUTO OFF",
    autozero=(":SYST:AZER:STAT OFF", ":SYST:AZER:STAT ON"),
    trigger_setup=(":INIT:CONT OFF", ":TRIG:SOUR IMM", ":TRIG:COUN 1", ":SAMP:COUN 1"),
    temp_setup=(":SENS:TEMP:TRAN FRTD", ":SENS:TEMP:FRTD:TYPE PT385", ":UNIT:TEMP C"),
)

KEITHLEY_DMM6500 = Dialect(
    name="keithley-dmm6500",
    description="Keithley DMM6500 / DAQ6510 in SCPI command mode",
    idn=("MODEL DMM6500", "MODEL DAQ6510"),
    identity="KEITHLEY INSTRUMENTS,MODEL DMM6500,04400000,1.7.7b",
    functions=_KEITHLEY_FUNCS,
    select=':SENS:FUNC "{f}"',
    nplc=":SENS:{f}:NPLC {nplc}",
    range=":SENS:{f}:RANG {range}",
    autorange_off=":SENS:{f}:RANG:AUTO OFF",
    autozero=(":SENS:{f}:AZER OFF", ":SENS:{f}:AZER ON"),
    trigger_setup=(':TRIG:LOAD "SimpleLoop", 1',),
    temp_setup=(":SENS:TEMP:TRAN FRTD", ":SENS:TEMP:RTD:FOUR PT385", ":SENS:TEMP:UNIT CELS"),
)

KEYSIGHT_34465A = Dialect(
    name="keysight-34465a",
    description="Keysight Truevolt 34460A/34461A/34465A/34470A (and the 34410A/34411A)",
    idn=("34465A", "34470A", "34461A", "34460A", "34410A", "34411A"),
    identity="Keysight Technologies,34465A,MY57500001,A.02.17-02.40-02.17-00.52-04-01",
    functions={"res": "RES", "fres": "FRES", "volt": "VOLT:DC", "temp": "TEMP"},
    select=':SENS:FUNC "{f}"',
    nplc=":SENS:{f}:NPLC {nplc}",
    range=":SENS:{f}:RANG {range}",
    autorange_off=":SENS:{f}:RANG:AUTO OFF",
    autozero=(":SENS:{f}:ZERO:AUTO OFF", ":SENS:{f}:ZERO:AUTO ON"),
    trigger_setup=(":TRIG:SOUR IMM", ":TRIG:COUN 1", ":SAMP:COUN 1", ":TRIG:DEL 0"),
    temp_setup=(":SENS:TEMP:TRAN FRTD", ":SENS:TEMP:TRAN:FRTD:RES 100",
                ":SENS:TEMP:TRAN:FRTD:TYPE 85", ":UNIT:TEMP C"),
)

SCPI_99 = Dialect(
    name="scpi-99",
    description="any SCPI-1999 meter or current source (the standard's command tree)",
    idn=(),
    identity="VO2RIG,SCPI-99 EMULATED INSTRUMENT,0,1.0",
    functions={"res": "RES", "fres": "FRES", "volt": "VOLT:DC", "temp": "TEMP", "curr": "CURR"},
    select=':SENS:FUNC "{f}"',
    nplc=":SENS:{f}:NPLC {nplc}",
    range=":SENS:{f}:RANG {range}",
    autorange_off=":SENS:{f}:RANG:AUTO OFF",
    autozero=(":SENS:{f}:ZERO:AUTO OFF", ":SENS:{f}:ZERO:AUTO ON"),
    trigger_setup=(":TRIG:SOUR IMM", ":TRIG:COUN 1"),
    source_setup=(":SOUR:FUNC CURR", ":SOUR:CURR:RANG {range}", ":SOUR:CURR 0",
                  ":SOUR:VOLT:PROT {compliance}"),
    compliance_query=":SOUR:VOLT:PROT?",
    level=":SOUR:CURR {value:.6E}",
    output_on=":OUTP ON",
    output_off=":OUTP OFF",
    output_query=":OUTP?",
    compliance_trip_query=":SOUR:VOLT:PROT:TRIP?",
)

DIALECTS: dict[str, Dialect] = {d.name: d for d in (KEITHLEY_2400, KEITHLEY_2000,
                                                      KEITHLEY_DMM6500, KEYSIGHT_34465A,
                                                      SCPI_99)}


def identity_matches(dialect: Dialect, idn: str, expected: str = "") -> bool:
    """Whether an *IDN? answer is of the configured model (`expected` overrides the table)."""
    text = idn.upper()
    if expected:
        return expected.upper() in text
    return not dialect.idn or any(p.upper() in text for p in dialect.idn)


def parse_error(reply: str) -> tuple[int, str]:
    """`-113,"Undefined header"` -> (-113, 'Undefined header'); raises ValueError."""
    code, _, message = reply.strip().partition(",")
    return int(code.strip().lstrip("+")), message.strip().strip('"')
