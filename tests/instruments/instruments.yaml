# pyvisa-sim instruments for the dialect tests (tests/instruments/test_dialects.py).
#
# Each device lists, as exact dialogue strings, the commands of its model's SCPI manual that
# the visa driver may send; anything else is a command error (-113 in the error queue, bit 5
# in *ESR?), so a dialect table that sends a command its model lacks fails at open. Readings
# come as the `:FETC?;*ESR?` message the driver sends each tick (a source's with its output
# state and compliance between: `:FETC?;:OUTP?;:SENS:VOLT:PROT:TRIP?;*ESR?`).
spec: "1.1"

devices:
  k2400:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: &eom
      TCPIP SOCKET: {q: "\n", r: "\n"}
      TCPIP INSTR: {q: "\n", r: "\n"}
      GPIB INSTR: {q: "\n", r: "\n"}
      USB INSTR: {q: "\n", r: "\n"}
    error: &errors
      status_register:
        - {q: "*ESR?", command_error: 32, query_error: 4}
      error_queue:
        - {q: ":SYST:ERR?", default: '+0,"No error"', command_error: '-113,"Undefined header"'}
    dialogues:
      - {q: "*IDN?", r: "KEITHLEY INSTRUMENTS INC.,MODEL 2400,4096001,C32"}
      - q: "*RST"
      - q: "*CLS"
      - q: ":SENS:FUNC:CONC ON"
      - q: ":SENS:RES:MODE MAN"
      - q: ':SENS:FUNC "CURR"'
      - q: ":SENS:CURR:NPLC 0.5"
      - q: ":SYST:AZER:STAT OFF"
      - q: ":FORM:ELEM CURR"
      - q: ":ARM:SOUR IMM"
      - q: ":ARM:COUN 1"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SOUR:FUNC CURR"
      - q: ":SOUR:CURR:MODE FIX"
      - q: ":SOUR:CURR:RANG 1"
      - q: ":INIT"
    properties:
      level:
        default: "0"
        # the source's tick: its read-back, output on, not in compliance, no error bits
        getter: {q: ":FETC?;:OUTP?;:SENS:VOLT:PROT:TRIP?;*ESR?", r: "{:s};1;0;0"}
        setter: {q: ":SOUR:CURR:LEV {:s}"}
        specs: {type: str}
      compliance:
        default: "21"
        getter: {q: ":SENS:VOLT:PROT?", r: "{:s}"}
        setter: {q: ":SENS:VOLT:PROT {:s}"}
        specs: {type: str}
      output:
        default: "OFF"
        getter: {q: ":OUTP?", r: "{:s}"}
        setter: {q: ":OUTP {:s}"}
        specs: {valid: ["ON", "OFF"], type: str}

  dmm6500:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "KEITHLEY INSTRUMENTS,MODEL DMM6500,04400000,1.7.7b"}
      - q: "*RST"
      - q: "*CLS"
      - q: ':SENS:FUNC "RES"'
      - q: ":SENS:RES:NPLC 1"
      - q: ":SENS:RES:RANG:AUTO OFF"
      - q: ":SENS:RES:RANG 1E+06"
      - q: ":SENS:RES:AZER OFF"
      - q: ':TRIG:LOAD "SimpleLoop", 1'
      - q: ":INIT"
      - {q: ":FETC?;*ESR?", r: "+2.00000000E+04;0"}
      - {q: "*ESR?", r: "0"}

  k34465a:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "Keysight Technologies,34465A,MY57500001,A.02.17-02.40-02.17-00.52-04-01"}
      - q: "*RST"
      - q: "*CLS"
      - q: ':SENS:FUNC "TEMP"'
      - q: ":SENS:TEMP:TRAN FRTD"
      - q: ":SENS:TEMP:TRAN:FRTD:RES 100"
      - q: ":SENS:TEMP:TRAN:FRTD:TYPE 85"
      - q: ":UNIT:TEMP C"
      - q: ":SENS:TEMP:NPLC 1"
      - q: ":SENS:TEMP:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "FRES"'
      - q: ":SENS:FRES:NPLC 1"
      - q: ":SENS:FRES:RANG:AUTO OFF"
      - q: ":SENS:FRES:RANG 1000"
      - q: ":SENS:FRES:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "VOLT:DC"'
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SENS:VOLT:DC:ZERO:AUTO OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SAMP:COUN 1"
      - q: ":TRIG:DEL 0"
      - q: ":INIT"
      # 50.0 C, or 119.40 ohm: a Pt100 at 50 C
      - {q: ":FETC?;*ESR?", r: "+5.00000000E+01;0"}
      - {q: ":READ?;*ESR?", r: "+5.00000000E+01;0"}

  k2000:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20 /A02"}
      - q: "*RST"
      - q: "*CLS"
      - q: ":SENS:FUNC 'VOLT:DC'"
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SYST:AZER:STAT OFF"
      - q: ":INIT:CONT OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SAMP:COUN 1"
      - q: ":INIT"
      - {q: ":FETC?;*ESR?", r: "+1.23450000E+00;0"}

  # a Keithley 2000 whose error queue holds an error, and one that was reset (power-on bit)
  k2000-error:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20 /A02"}
      - q: "*RST"
      - q: "*CLS"
      - q: ":SENS:FUNC 'VOLT:DC'"
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SYST:AZER:STAT OFF"
      - q: ":INIT:CONT OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SAMP:COUN 1"
      - q: ":INIT"
      - {q: ":FETC?;*ESR?", r: "+1.23450000E+00;16"}
      - {q: ":SYST:ERR?", r: '-222,"Data out of range"'}
  k2000-reset:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20 /A02"}
      - q: "*RST"
      - q: "*CLS"
      - q: ":SENS:FUNC 'VOLT:DC'"
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SYST:AZER:STAT OFF"
      - q: ":INIT:CONT OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SAMP:COUN 1"
      - q: ":INIT"
      - {q: ":FETC?;*ESR?", r: "+1.23450000E+00;128"}
  k2000-garbage:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20 /A02"}
      - q: "*RST"
      - q: "*CLS"
      - q: ":SENS:FUNC 'VOLT:DC'"
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SYST:AZER:STAT OFF"
      - q: ":INIT:CONT OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SAMP:COUN 1"
      - q: ":INIT"
      - {q: ":FETC?;*ESR?", r: "#%&@!?~"}

  # any SCPI-1999 instrument: the standard's command tree, source and meter in one
  scpi99-source:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "ACME,TEC-SOURCE-METER 9000,0001,1.0"}
      - {q: ":READ?;:OUTP?;:SOUR:VOLT:PROT:TRIP?;*ESR?", r: "+0.00000000E+00;1;0;0"}
      - q: "*RST"
      - q: "*CLS"
      - q: ':SENS:FUNC "CURR"'
      - q: ":SENS:CURR:NPLC 1"
      - q: ":SENS:CURR:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "FRES"'
      - q: ":SENS:FRES:NPLC 1"
      - q: ":SENS:FRES:RANG:AUTO OFF"
      - q: ":SENS:FRES:RANG 1000"
      - q: ":SENS:FRES:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "RES"'
      - q: ":SENS:RES:NPLC 1"
      - q: ":SENS:RES:RANG:AUTO OFF"
      - q: ":SENS:RES:RANG 1E+06"
      - q: ":SENS:RES:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "VOLT:DC"'
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SENS:VOLT:DC:ZERO:AUTO OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SOUR:FUNC CURR"
      - q: ":SOUR:CURR:RANG 1"
      - q: ":INIT"
    properties:
      level:
        default: "0"
        getter: {q: ":FETC?;:OUTP?;:SOUR:VOLT:PROT:TRIP?;*ESR?", r: "{:s};1;0;0"}
        setter: {q: ":SOUR:CURR {:s}"}
        specs: {type: str}
      compliance:
        default: "5"
        getter: {q: ":SOUR:VOLT:PROT?", r: "{:s}"}
        setter: {q: ":SOUR:VOLT:PROT {:s}"}
        specs: {type: str}
      output:
        default: "OFF"
        getter: {q: ":OUTP?", r: "{:s}"}
        setter: {q: ":OUTP {:s}"}
        specs: {valid: ["ON", "OFF"], type: str}

  scpi99-meter:
    delimiter: ""  # one reply per message, its parts joined by ";" as SCPI has it
    eom: *eom
    error: *errors
    dialogues:
      - {q: "*IDN?", r: "ACME,DMM 42,0001,1.0"}
      - q: "*RST"
      - q: "*CLS"
      - q: ':SENS:FUNC "CURR"'
      - q: ":SENS:CURR:NPLC 1"
      - q: ":SENS:CURR:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "FRES"'
      - q: ":SENS:FRES:NPLC 1"
      - q: ":SENS:FRES:RANG:AUTO OFF"
      - q: ":SENS:FRES:RANG 1000"
      - q: ":SENS:FRES:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "RES"'
      - q: ":SENS:RES:NPLC 1"
      - q: ":SENS:RES:RANG:AUTO OFF"
      - q: ":SENS:RES:RANG 1E+06"
      - q: ":SENS:RES:ZERO:AUTO OFF"
      - q: ':SENS:FUNC "VOLT:DC"'
      - q: ":SENS:VOLT:DC:NPLC 1"
      - q: ":SENS:VOLT:DC:RANG:AUTO OFF"
      - q: ":SENS:VOLT:DC:RANG 10"
      - q: ":SENS:VOLT:DC:ZERO:AUTO OFF"
      - q: ":TRIG:SOUR IMM"
      - q: ":TRIG:COUN 1"
      - q: ":SOUR:FUNC CURR"
      - q: ":SOUR:CURR:RANG 1"
      - q: ":INIT"
      - {q: ":READ?;*ESR?", r: "+1.00000000E+02;0"}
      - {q: ":FETC?;*ESR?", r: "+1.00000000E+02;0"}

resources:
  TCPIP::10.0.0.1::5025::SOCKET: {device: k2400}
  TCPIP::10.0.0.2::5025::SOCKET: {device: dmm6500}
  TCPIP::10.0.0.3::5025::SOCKET: {device: k34465a}
  TCPIP::10.0.0.4::5025::SOCKET: {device: k2000}
  TCPIP::10.0.0.5::5025::SOCKET: {device: k2000-error}
  TCPIP::10.0.0.6::5025::SOCKET: {device: k2000-reset}
  TCPIP::10.0.0.7::5025::SOCKET: {device: k2000-garbage}
  USB0::0x1234::0x5678::SN1::INSTR: {device: scpi99-source}
  USB0::0x1234::0x5678::SN2::INSTR: {device: scpi99-meter}
  USB0::0x1234::0x5678::SN3::INSTR: {device: scpi99-meter}
  USB0::0x1234::0x5678::SN4::INSTR: {device: scpi99-meter}
