// Runs the board firmware image (the bytes that are flashed) in rp2040js, with
// models of the parts on its buses, and talks to a controlling process over
// stdin/stdout, one JSON object per line (see README.md in this directory).
//
//   node harness.mjs --image vo2rig_board.uf2 [--virtual SECONDS] [--bus-timing]
//                    [--status-ms 20] [--baud 115200]
//
// rp2040js has no boot ROM image: the harness does what the boot ROM does after
// boot2 (VTOR = 0x10000100, SP and PC from the application's vector table).
// The emulator runs on its own virtual clock; in the default mode the harness
// keeps that clock in step with the wall clock (running until virtual time
// reaches wall time, then yielding) and reports how far it lags.
// With --virtual S it runs S seconds of virtual time as fast as it can, with
// constant analogue inputs, and prints the probe block (loop-time measurement).
import { readFileSync } from 'node:fs';
import { createInterface } from 'node:readline';
import { BasePeripheral, GPIOPinState, I2CMode, Simulator } from 'rp2040js';

// ---- arguments ---------------------------------------------------------------------------
const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const IMAGE = opt('--image');
const VIRTUAL_S = opt('--virtual') === undefined ? null : Number(opt('--virtual'));
const BUS_TIMING = args.includes('--bus-timing');
const STATUS_MS = Number(opt('--status-ms', '20'));
const BAUD = Number(opt('--baud', '460800'));
const RX_FILE = opt('--rx-file'); // virtual mode: host lines fed one per --rx-period-ms
const RX_PERIOD_NS = Number(opt('--rx-period-ms', '62.5')) * 1e6; // the firmware's HOST_BAUD (pins.h)
if (!IMAGE) {
  process.stderr.write('harness: --image FILE (.uf2 or .bin) is required\n');
  process.exit(2);
}

// ---- the board (pins.h, probe.h) -------------------------------------------------------------
const PIN = { CS_RTD: 17, CS_FILM: 20, DRDY_RTD: 21, DRDY_FILM: 22, DRIVE: 12, LED: 25 };
const ADDR = { ADS1115: 0x48, MCP4725: 0x60 };
const PROBE = 0x20000000;
const PROBE_MAGIC = 0x76623270;
const R_REF_OHM = 1620.0; // RTD reference resistor (ratiometric)
const FILM_REF_V = 2.5; // REF5025 on REFP0 of the film ADC
const INA159_GAIN = 0.2; // PSD level translator
const INA240_V_PER_A = 1.0; // gain 20 on 50 mOhm
const FLASH_BASE = 0x10000000;

function loadImage(path) {
  const blob = readFileSync(path);
  if (!path.endsWith('.uf2')) return new Uint8Array(blob);
  const parts = [];
  let top = 0;
  for (let k = 0; k + 512 <= blob.length; k += 512) {
    const v = new DataView(blob.buffer, blob.byteOffset + k, 512);
    if (v.getUint32(0, true) !== 0x0a324655 || v.getUint32(508, true) !== 0x0ab16f30) {
      throw new Error(`${path}: UF2 block ${k / 512} has bad magic numbers`);
    }
    const addr = v.getUint32(12, true) - FLASH_BASE;
    const size = v.getUint32(16, true);
    parts.push([addr, blob.subarray(k + 32, k + 32 + size)]);
    top = Math.max(top, addr + size);
  }
  const image = new Uint8Array(top).fill(0xff);
  for (const [addr, data] of parts) image.set(data, addr);
  return image;
}
const image = loadImage(IMAGE);

// ---- output to the controller ------------------------------------------------------------------
const out = (obj) => process.stdout.write(JSON.stringify(obj) + '\n');
const quietLogger = {
  debug() {}, info() {}, warn() {},
  error(component, message) { process.stderr.write(`rp2040js ${component}: ${message}\n`); },
};

// ---- analogue inputs (from the controller's plant) ------------------------------------------------
const analog = { film_V: 0.5, rtd_ohm: 110.0, psd_V: 0.0, current_A: 0.0 };
const faults = { dacFail: false, drdyStop: { rtd: false, film: false }, hangUntilNs: 0 };

// ---- ADS1220 (SPI mode 1, continuous conversion, DRDY) --------------------------------------------
const ADS1220_PERIOD_NS = [50e6, 22.2e6, 11.1e6, 5.6e6, 3.1e6, 1.7e6, 1.1e6]; // 20..1000 SPS
class ADS1220 {
  constructor(name, drdyPin, input) {
    this.name = name;
    this.drdyPin = drdyPin;
    this.input = input; // (regs) -> [differential input V, reference V]
    this.reg = [0, 0, 0, 0];
    this.selected = false;
    this.pending = []; // bytes still expected by a WREG
    this.wregAt = 0;
    this.out = []; // bytes to shift out
    this.dataReady = false;
    this.code = 0;
    this.converting = false;
    this.nextNs = 0;
    this.conversions = 0;
  }
  get periodNs() { return ADS1220_PERIOD_NS[(this.reg[1] >> 5) & 7] ?? 50e6; }
  get continuous() { return (this.reg[1] & 0x04) !== 0; }
  reset() { this.reg = [0, 0, 0, 0]; this.converting = false; this.setDrdy(false); }
  start(nowNs) { this.converting = true; this.nextNs = nowNs + this.periodNs; this.setDrdy(false); }
  setDrdy(ready) {
    this.dataReady = ready;
    if (board) board.mcu.gpio[this.drdyPin].setInputValue(!ready); // active low
  }
  convert() {
    const [vin, vref] = this.input(this.reg);
    const gainLog2 = this.reg[0] & 0x01 ? 0 : (this.reg[0] >> 1) & 7; // PGA bypass: gain 1
    const gain = 1 << gainLog2;
    let code = vref > 0 ? Math.round((vin * gain / vref) * 8388608) : 0;
    code = Math.max(-8388608, Math.min(8388607, code));
    this.code = code;
    this.conversions++;
  }
  tick(nowNs) {
    if (!this.converting || nowNs < this.nextNs) return;
    if (faults.drdyStop[this.name]) { this.nextNs = nowNs + this.periodNs; return; }
    this.convert();
    this.setDrdy(true);
    this.nextNs = this.continuous ? this.nextNs + this.periodNs : Infinity;
    if (!this.continuous) this.converting = false;
  }
  select(on) {
    this.selected = on;
    if (on) {
      this.out = this.dataReady ? [(this.code >> 16) & 0xff, (this.code >> 8) & 0xff, this.code & 0xff] : [];
    }
  }
  byte(rx, nowNs) {
    // The data of a ready conversion shifts out on the first 24 clocks after /CS.
    const tx = this.out.length ? this.out.shift() : 0xff;
    if (this.dataReady && this.out.length === 0 && tx !== 0xff) this.setDrdy(false);
    if (this.pending.length) {
      this.reg[this.wregAt++] = rx;
      this.pending.pop();
      return tx;
    }
    if (rx === 0x06) this.reset();
    else if (rx === 0x08) this.start(nowNs);
    else if (rx === 0x02) this.converting = false;
    else if ((rx & 0xf0) === 0x40) {
      this.wregAt = (rx >> 2) & 3;
      this.pending = new Array((rx & 3) + 1).fill(0);
    } else if ((rx & 0xf0) === 0x20) {
      const first = (rx >> 2) & 3;
      for (let k = 0; k <= (rx & 3); k++) this.out.push(this.reg[(first + k) & 3]);
    } else if (rx === 0x10 && this.dataReady) {
      this.out = [(this.code >> 16) & 0xff, (this.code >> 8) & 0xff, this.code & 0xff];
    }
    return tx;
  }
}
// Film: AIN0 single-ended against AVSS; reference internal 2.048 V or REFP0 = 2.5 V.
const film = new ADS1220('film', PIN.DRDY_FILM, (r) => {
  const vref = ((r[2] >> 6) & 3) === 1 ? FILM_REF_V : ((r[2] >> 6) & 3) === 0 ? 2.048 : 0;
  return [((r[0] >> 4) & 0xf) === 0x8 ? analog.film_V : 0, vref];
});
// RTD: AIN1-AIN2 across the Pt100, IDAC1 on AIN0 through Pt100 and R_REF: ratiometric.
const rtd = new ADS1220('rtd', PIN.DRDY_RTD, (r) => {
  const idacOn = (r[2] & 7) !== 0 && ((r[3] >> 5) & 7) === 1;
  const iA = [0, 10e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1000e-6, 1500e-6][r[2] & 7];
  const vref = ((r[2] >> 6) & 3) === 1 ? (idacOn ? iA * R_REF_OHM : 0) : 2.048;
  const vin = ((r[0] >> 4) & 0xf) === 0x3 && idacOn ? iA * analog.rtd_ohm : 0;
  return [vin, vref];
});

// ---- ADS1115 (I2C, single-shot) ---------------------------------------------------------------------
const ADS1115_FSR = [6.144, 4.096, 2.048, 1.024, 0.512, 0.256, 0.256, 0.256];
const ADS1115_SPS = [8, 16, 32, 64, 128, 250, 475, 860];
const ads1115 = {
  pointer: 0, config: 0x8583, conversion: 0, doneNs: 0, rx: [],
  startConversion(nowNs) {
    this.doneNs = nowNs + 1e9 / ADS1115_SPS[(this.config >> 5) & 7] + 10e3;
    const mux = (this.config >> 12) & 7;
    const fsr = ADS1115_FSR[(this.config >> 9) & 7];
    const v = mux === 0 ? INA159_GAIN * analog.psd_V : mux === 3 ? INA240_V_PER_A * analog.current_A : 0;
    this.conversion = Math.max(-32768, Math.min(32767, Math.round(v / fsr * 32768)));
  },
  readRegister(nowNs) {
    if (this.pointer === 0) return this.conversion & 0xffff;
    const busy = nowNs < this.doneNs;
    return (this.config & 0x7fff) | (busy ? 0 : 0x8000);
  },
};

// ---- MCP4725 (I2C 12-bit DAC with EEPROM) ---------------------------------------------------------
const mcp4725 = {
  eeprom: 0x800, dac: 0x800, pd: 0, rx: [], readBytes: [], writes: 0, failedWrites: 0,
  powerOn() { this.dac = this.eeprom; this.pd = 0; },
  apply(bytes) {
    // Fast mode: pairs [0 0 PD1 PD0 D11..D8] [D7..D0]; write DAC (+EEPROM): [C2 C1 C0 x x PD1 PD0 x] [D11..D4] [D3..D0 x x x x].
    if (!bytes.length) return;
    if ((bytes[0] & 0xc0) === 0) {
      for (let k = 0; k + 1 < bytes.length; k += 2) {
        this.pd = (bytes[k] >> 4) & 3;
        this.dac = ((bytes[k] & 0x0f) << 8) | bytes[k + 1];
      }
    } else if (bytes.length >= 3 && ((bytes[0] >> 5) === 2 || (bytes[0] >> 5) === 3)) {
      this.pd = (bytes[0] >> 1) & 3;
      this.dac = (bytes[1] << 4) | (bytes[2] >> 4);
      if ((bytes[0] >> 5) === 3) this.eeprom = this.dac;
    }
    this.writes++;
    reportOutput();
  },
  readout() {
    return [0x80 | (this.pd << 1), this.dac >> 4, (this.dac & 0xf) << 4,
      (this.pd << 5) | (this.eeprom >> 8), this.eeprom & 0xff];
  },
};

// ---- the chip ---------------------------------------------------------------------------------------
class ChipReset extends BasePeripheral {
  // VREG_AND_CHIP_RESET (not modelled by rp2040js): CHIP_RESET.HAD_POR after a power-on.
  constructor(mcu, name, por) { super(mcu, name); this.por = por; }
  readUint32(offset) { return offset === 0x8 ? (this.por ? 1 << 8 : 0) : 0; }
  writeUint32() {}
}

let board = null; // { mcu, clock }
let started = false; // warm-up done, running on the wall clock
let wall0 = 0n;
let v0 = 0;
let vbaseNs = 0; // virtual time before the current chip's clock
let resets = 0;
let lastReset = 'power-on';
const nowNs = () => vbaseNs + board.clock.nanos;

function boot(reason) {
  if (board) vbaseNs += board.clock.nanos;
  faults.hangUntilNs = 0; // a reset ends a hang
  // A fresh chip and clock: the Simulator builds them (its own run loop is not used).
  const { rp2040: mcu, clock } = new Simulator();
  mcu.logger = quietLogger;
  mcu.flash.set(image, 0);
  mcu.peripherals[0x40064] = new ChipReset(mcu, 'VREG_AND_CHIP_RESET_BASE', reason === 'power-on');
  if (reason === 'watchdog') mcu.peripherals[0x40058].reason = 1; // REASON.TIMER
  // The trigger resets the chip: stop its countdown too. Left running, rp2040js re-arms the
  // alarm of a decrementing timer that has reached its target 0 ns ahead, and the clock's
  // tick() would call it again forever (the emulator hung on every watchdog reset).
  const wdog = mcu.peripherals[0x40058];
  wdog.onWatchdogTrigger = () => { wdog.alarm.enable = false; pendingReset = 'watchdog'; };
  // What the boot ROM does once boot2 has set up XIP: vector into the application.
  const vtor = FLASH_BASE + 0x100;
  mcu.core.VTOR = vtor;
  mcu.core.SP = mcu.readUint32(vtor);
  mcu.core.PC = mcu.readUint32(vtor + 4) & ~1;
  board = { mcu, clock };
  wire(mcu);
  if (reason !== 'watchdog') { // the parts lose power too
    mcp4725.powerOn();
    film.reset();
    rtd.reset();
    ads1115.config = 0x8583;
  }
  film.setDrdy(film.dataReady);
  rtd.setDrdy(rtd.dataReady);
  if (started) {
    resets++;
    out({ event: 'reset', reason, t_us: Math.round(nowNs() / 1e3) });
  }
  lastReset = reason;
  drive = false;
  reportOutput();
}
let pendingReset = null;

// ---- wiring: UART0, SPI0 (+/CS, DRDY), I2C0, the drive-enable pin ------------------------------------
let drive = false;
let lastOutput = '';
function reportOutput() {
  const key = `${mcp4725.dac}/${mcp4725.pd}/${drive}`;
  if (key === lastOutput) return;
  lastOutput = key;
  out({ dac: mcp4725.dac, pd: mcp4725.pd, drive, t_us: board ? Math.round(nowNs() / 1e3) : 0 });
}

let txBuf = [];
function wire(mcu) {
  mcu.uart[0].onByte = (b) => { txBuf.push(b); };
  const spi = mcu.spi[0];
  spi.onTransmit = (value) => {
    const t = nowNs();
    let rx = 0xff;
    for (const dev of [rtd, film]) if (dev.selected) rx = dev.byte(value, t);
    if (BUS_TIMING) {
      const alarm = board.clock.createAlarm(() => spi.completeTransmit(rx));
      alarm.schedule(8e9 / Math.max(1, spi.clockFrequency));
    } else {
      spi.completeTransmit(rx);
    }
  };
  const cs = (pin, dev) => mcu.gpio[pin].addListener((state) => dev.select(state === GPIOPinState.Low));
  cs(PIN.CS_RTD, rtd);
  cs(PIN.CS_FILM, film);
  mcu.gpio[PIN.DRIVE].addListener((state) => { drive = state === GPIOPinState.High; reportOutput(); });

  const i2c = mcu.i2c[0];
  let target = null;
  let mode = I2CMode.Write;
  let bytes = [];
  let readQueue = [];
  const later = (fn, bits) => {
    if (!BUS_TIMING) return fn();
    board.clock.createAlarm(fn).schedule(bits * 2500); // 400 kHz
  };
  i2c.onStart = () => later(() => i2c.completeStart(), 1);
  i2c.onConnect = (address, m) => {
    mode = m;
    bytes = [];
    const ack = address === ADDR.ADS1115 || (address === ADDR.MCP4725 && !faults.dacFail);
    if (address === ADDR.MCP4725 && faults.dacFail) mcp4725.failedWrites++;
    target = ack ? address : null;
    if (target === ADDR.ADS1115 && m === I2CMode.Read) {
      const v = ads1115.readRegister(nowNs());
      readQueue = [v >> 8, v & 0xff];
    } else if (target === ADDR.MCP4725 && m === I2CMode.Read) {
      readQueue = mcp4725.readout();
    }
    later(() => i2c.completeConnect(ack), 9);
  };
  i2c.onWriteByte = (value) => {
    bytes.push(value);
    // The ADS1115's first byte is its pointer, in effect at once: a read after a
    // repeated start (no STOP) reads the register just pointed at.
    if (target === ADDR.ADS1115 && bytes.length === 1) ads1115.pointer = value & 3;
    later(() => i2c.completeWrite(target !== null), 9);
  };
  i2c.onReadByte = () => {
    const v = readQueue.length ? readQueue.shift() : 0xff;
    later(() => i2c.completeRead(v), 9);
  };
  i2c.onStop = () => {
    if (target === ADDR.MCP4725 && mode === I2CMode.Write) mcp4725.apply(bytes);
    if (target === ADDR.ADS1115 && mode === I2CMode.Write && bytes.length) {
      if (bytes.length >= 3 && ads1115.pointer === 1) {
        ads1115.config = (bytes[1] << 8) | bytes[2];
        if (ads1115.config & 0x8000) ads1115.startConversion(nowNs());
      }
    }
    bytes = [];
    later(() => i2c.completeStop(), 1);
  };
}

// ---- the probe block -------------------------------------------------------------------------------
function probe() {
  const r = (k) => board.mcu.readUint32(PROBE + 4 * k) >>> 0;
  const magic = r(0);
  return {
    running: magic === PROBE_MAGIC,
    state: magic === PROBE_MAGIC ? String.fromCharCode(r(1)) : '?',
    dac_code: r(2), rx_ok: r(3), rx_bad: r(4), flags: r(5),
    loop_max_cycles: r(6), loop_passes: r(7), rx_overflows: r(8),
  };
}

// ---- running -------------------------------------------------------------------------------------------
const rxQueue = [];
const BYTE_NS = 10e9 / BAUD; // 8N1
let rxNextNs = 0;
const CYCLE_NS = 8; // 125 MHz

function runUntil(targetNs) {
  const { mcu, clock } = board;
  const core = mcu.core;
  while (nowNs() < targetNs) {
    const t = nowNs();
    if (rxQueue.length && t >= rxNextNs && !mcu.uart[0].rxFIFO.full) {
      mcu.uart[0].feedByte(rxQueue.shift());
      rxNextNs = t + BYTE_NS;
    }
    film.tick(t);
    rtd.tick(t);
    let horizon = targetNs;
    for (const dev of [film, rtd]) if (dev.converting && dev.nextNs > t) horizon = Math.min(horizon, dev.nextNs);
    if (rxQueue.length) horizon = Math.min(horizon, Math.max(rxNextNs, t + 1000));
    loops++;
    if (faults.hangUntilNs > t) { // a hung firmware: time passes, no instruction runs
      const step = Math.min(horizon, faults.hangUntilNs) - t;
      const toAlarm = clock.nanosToNextAlarm;
      clock.tick(Math.max(1, toAlarm > 0 ? Math.min(step, toAlarm) : step));
    } else if (core.waiting && (core.pendingInterrupts & core.enabledInterrupts)) {
      // WFI ends on any pending enabled interrupt, PRIMASK or not (ARMv6-M B1.5.19);
      // rp2040js wakes the core only when an interrupt becomes pending while it sleeps.
      core.waiting = false;
    } else if (core.waiting) {
      const toAlarm = clock.nanosToNextAlarm;
      const step = horizon - t;
      clock.tick(Math.max(1, toAlarm > 0 ? Math.min(step, toAlarm) : step));
    } else {
      // Instructions in batches of 8 between clock ticks: the timer and the alarms then
      // see time at most 8 instructions late, and the clock's bookkeeping costs an eighth.
      for (let i = 0; i < 512 && !core.waiting && !pendingReset && !txBuf.length; i++) {
        let cycles = 0;
        for (let j = 0; j < 8 && !core.waiting; j++) cycles += core.executeInstruction();
        clock.tick(cycles * CYCLE_NS);
      }
    }
    if (pendingReset) {
      const why = pendingReset;
      pendingReset = null;
      boot(why);
      return;
    }
    if (txBuf.length) {
      out({ tx: Buffer.from(txBuf).toString('hex') });
      txBuf = [];
      if (turn.since !== null && !rxQueue.length) { // request in, reply out: wall time here
        const ms = performance.now() - turn.since;
        turn.n++; turn.sum += ms; turn.max = Math.max(turn.max, ms); turn.since = null;
      }
    }
  }
}

const turn = { n: 0, sum: 0, max: 0, since: null };
function command(msg) {
  if (msg.rx) {
    for (const b of Buffer.from(msg.rx, 'hex')) rxQueue.push(b);
    if (turn.since === null) turn.since = performance.now();
  }
  if (msg.analog) Object.assign(analog, msg.analog);
  if (msg.fault) {
    const f = msg.fault;
    if (f === 'dac-fail') faults.dacFail = msg.on !== false;
    else if (f === 'drdy-stop') {
      for (const n of msg.adc === 'all' || !msg.adc ? ['rtd', 'film'] : [msg.adc]) faults.drdyStop[n] = msg.on !== false;
    } else if (f === 'hang') faults.hangUntilNs = nowNs() + (msg.seconds ?? 1) * 1e9;
    else if (f === 'reset' || f === 'brownout') { faults.hangUntilNs = 0; pendingReset = 'power-on'; }
  }
  if (msg.status) sendStatus();
  if (msg.quit) process.exit(0);
  if (msg.start && !started) start(msg.warmup ?? '');
}

// Warm-up: run the given host frames and a second of virtual time as fast as possible,
// so the JavaScript engine has compiled the emulator's hot paths before wall-clock
// mode begins, then power the chip up afresh and start in step with the wall clock.
function start(warmupHex) {
  const t0 = Date.now();
  for (const b of Buffer.from(warmupHex, 'hex')) rxQueue.push(b);
  const end = nowNs() + 0.6e9;
  while (nowNs() < end) runUntil(end);
  txBuf = [];
  rxQueue.length = 0;
  resets = 0;
  lastOutput = '';
  board = null;
  vbaseNs = 0;
  boot('power-on');
  lastReset = 'power-on';
  started = true;
  out({ event: 'started', warmup_wall_s: (Date.now() - t0) / 1e3 });
  wall0 = process.hrtime.bigint();
  v0 = nowNs();
  step();
}

function sendStatus() {
  out({ status: { ...probe(), t_us: Math.round(nowNs() / 1e3), lag_ms: lagMs, resets,
    turnaround_ms: { n: turn.n, mean: turn.n ? turn.sum / turn.n : 0, max: turn.max },
    last_reset: lastReset, dac: mcp4725.dac, pd: mcp4725.pd, drive,
    dac_writes: mcp4725.writes, dac_failed_writes: mcp4725.failedWrites,
    conversions: { rtd: rtd.conversions, film: film.conversions } } });
}

let lagMs = 0;
let loops = 0;
boot('power-on');
out({ event: 'ready', image: IMAGE, bytes: image.length, mode: VIRTUAL_S === null ? 'wall-clock' : 'virtual', bus_timing: BUS_TIMING });

if (VIRTUAL_S !== null) {
  const t0 = Date.now();
  const lines = RX_FILE ? readFileSync(RX_FILE, 'latin1').split('\n').filter((l) => l).map((l) => l + '\n') : [];
  started = true;
  let k = 0;
  for (let t = 0.2e9; t < VIRTUAL_S * 1e9; t += lines.length ? RX_PERIOD_NS : 1e9) {
    while (nowNs() < t) runUntil(t);
    if (lines.length) for (const b of Buffer.from(lines[k++ % lines.length], 'latin1')) rxQueue.push(b);
    txBuf = [];
  }
  while (nowNs() < VIRTUAL_S * 1e9) runUntil(VIRTUAL_S * 1e9);
  sendStatus();
  out({ event: 'done', virtual_s: VIRTUAL_S, wall_s: (Date.now() - t0) / 1e3 });
  process.exit(0);
}

const rl = createInterface({ input: process.stdin });
rl.on('line', (line) => {
  try { command(JSON.parse(line)); } catch (e) { process.stderr.write(`harness: bad command ${line}: ${e}\n`); }
});
rl.on('close', () => process.exit(0));

let nextStatusNs = 0;
function step() {
  const wallNs = Number(process.hrtime.bigint() - wall0);
  const target = v0 + wallNs;
  const sliceEnd = Math.min(target, nowNs() + 2e6); // yield to I/O at least every 2 ms virtual
  const w0 = performance.now();
  const v0s = nowNs();
  loops = 0;
  runUntil(sliceEnd);
  if (process.env.HARNESS_DEBUG && performance.now() - w0 > 30) {
    process.stderr.write(`slow slice: ${(performance.now() - w0).toFixed(0)} ms wall for ${((nowNs() - v0s) / 1e6).toFixed(2)} ms virtual, ${loops} loops, PC ${board.mcu.core.PC.toString(16)}\n`);
  }
  lagMs = Math.max(0, (target - nowNs()) / 1e6);
  if (wallNs >= nextStatusNs) { sendStatus(); nextStatusNs = wallNs + STATUS_MS * 1e6; }
  if (nowNs() < target - 1e6) setImmediate(step);
  else setTimeout(step, 1);
}
