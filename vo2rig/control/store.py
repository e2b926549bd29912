"""Saved synthesised controllers: `config/controllers/<name>.yaml`.

`vo2rig design` writes one file per synthesised controller: the continuous
controller, its difference equations at the loop period, and provenance
(weights, gamma, method, date, software). The daemon only loads the numbers,
and refuses a file that does not fit the running config: wrong format or
name, damaged numbers (a checksum covers them), a different sample time or
discretisation, or a design config (model, weights, synthesis options) that
changed since the file was written.

The file is reproducible: nothing run-dependent (synthesis time) is kept; the
discrete controller (balanced real Schur form, what the loop runs) and the derived
zeros, poles and polynomials are written to 12 significant digits, far below the
synthesis' numerical noise; the continuous realisation, whose entries span seven
decades (its zeros move by 1e-5 when its entries are rounded to 12 digits), is
written exactly. A re-run whose controller (matrices, gamma) agrees with the
file's to 1e-9 relative leaves the file untouched, date included: `vo2rig design`
changes a tracked file only when the controller changed.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vo2rig.config.builtin import tried
from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, to_plain
from vo2rig.control.cascade import CascadeGains
from vo2rig.control.config import ControlConfig
from vo2rig.control.hysteresis import HysteresisParams
from vo2rig.control.lti import DiscreteController, StateSpace

FORMAT = "vo2rig-controller/1"
DIGITS = 12  # significant digits of every number written
SAME_REL = 1e-9  # a re-synthesised controller this close to the saved one keeps the file


def controller_path(
    cfg: ControlConfig, name: str, controllers_dir: str | Path | None = None
) -> Path:
    base = cfg.controllers_dir if controllers_dir is None else controllers_dir
    return Path(base) / f"{name}.yaml"


def find_controller(cfg: ControlConfig, name: str,
                    controllers_dir: str | Path | tuple[Path, ...] | None = None) -> Path:
    """The saved controller `name` to load. `controllers_dir` is one directory, or a search
    path (the rig's own, then the package's: `LoadedConfig.controller_dirs`) whose first file
    wins; found in none of several, a ConfigError names each place tried."""
    if not isinstance(controllers_dir, tuple):
        return controller_path(cfg, name, controllers_dir)
    paths = [controller_path(cfg, name, d) for d in controllers_dir]
    for p in paths:
        if p.is_file():
            return p
    raise ConfigError("", "", f"no saved controller {name!r} ({tried(paths)}); run "
                      f"`vo2rig design --controller {name}` to create it")


def design_fingerprint(cfg: ControlConfig, name: str) -> str:
    """sha256 of the config that determines a synthesised controller."""
    parts: dict[str, Any] = {
        "controller": name,
        "model": to_plain(cfg.model),
        "weights": to_plain(cfg.weights),
        "synthesis": {"gamma_backoff": cfg.synthesis.gamma_backoff},
    }
    if name == "hinf-integral":
        parts["hinf_integral"] = to_plain(cfg.hinf_integral)
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def canonical(v: float) -> float:
    """`v` to DIGITS significant digits (and -0.0 as 0.0): the same text on every run."""
    x = float(f"{float(v):.{DIGITS}g}")
    return 0.0 if x == 0.0 else x


def _mat(a: np.ndarray) -> list[list[float]]:
    return [[canonical(v) for v in row] for row in np.atleast_2d(a)]


def _exact(a: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(a)]


def _roots(r: np.ndarray) -> list[list[float]]:
    return [[canonical(complex(x).real), canonical(complex(x).imag)] for x in r]


def _same(a: Any, b: Any) -> bool:
    """Same structure and text, numbers equal to SAME_REL."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=SAME_REL, abs_tol=1e-12)
    return bool(a == b)


def _write(path: Path, name: str, body: dict[str, Any]) -> None:
    """Write the controller file atomically (a temporary file renamed over it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(f"# {name}: written by `vo2rig design --controller {name}`; do not edit.\n")
            yaml.safe_dump(body, fh, sort_keys=False, default_flow_style=None, width=100)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _saved(path: Path) -> dict[str, Any] | None:
    """The controller file at `path` as it stands, or None (missing, unreadable, not one)."""
    try:
        old = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    if not isinstance(old, dict) or not isinstance(old.get("provenance"), dict):
        return None
    return old


def _lasting_provenance(body: dict[str, Any]) -> dict[str, Any]:
    """The provenance but what changes at every write (its date and software)."""
    return {k: v for k, v in body["provenance"].items() if k not in ("created_utc", "software")}


def _unchanged(path: Path, body: dict[str, Any]) -> bool:
    """True if `path` already holds this controller (its date and software aside)."""
    old = _saved(path)
    if old is None or old.get("checksum_sha256") != _checksum(old):
        return False  # damaged or edited: write it anew
    # derived from the continuous matrices, and far more sensitive than they are
    derived = ("zeros_rad_s", "poles_rad_s", "zpk_gain")

    def comparable(b: dict[str, Any]) -> dict[str, Any]:
        prov = _lasting_provenance(b)
        cont = b.get("continuous")
        if isinstance(cont, dict):
            cont = {k: v for k, v in cont.items() if k not in derived}
        return {**{k: v for k, v in b.items() if k != "checksum_sha256"}, "provenance": prov,
                "continuous": cont}

    return _same(comparable(old), comparable(body))


def _checksum(body: dict[str, Any]) -> str:
    keyed = {k: body[k] for k in ("controller", "continuous", "discrete")}
    return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()


def save_controller(
    path: Path,
    name: str,
    cont: StateSpace,
    disc: DiscreteController,
    provenance: dict[str, Any],
) -> bool:
    """Write the controller file atomically (a reader never sees half a file).

    Returns False, leaving the file as it is, when it already holds this controller.
    """
    z, p, k = cont.zpk()
    num, den = disc.tf()
    body: dict[str, Any] = {
        "format": FORMAT,
        "controller": name,
        "provenance": {
            "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            **provenance,
        },
        "continuous": {
            "A": _exact(cont.A), "B": _exact(cont.B), "C": _exact(cont.C), "D": _exact(cont.D),
            "zeros_rad_s": _roots(np.atleast_1d(z)),
            "poles_rad_s": _roots(np.atleast_1d(p)),
            "zpk_gain": canonical(float(np.real(k))),
        },
        "discrete": {
            "method": disc.method,
            "sample_time_s": disc.sample_time_s,
            "residualised_poles_rad_s": _roots(np.asarray(disc.residualised_poles_rad_s)),
            "A": _mat(disc.A), "B": _mat(disc.B), "C": _mat(disc.C), "D": _mat(disc.D),
            "num": [canonical(v) for v in num],
            "den": [canonical(v) for v in den],
        },
    }
    body["checksum_sha256"] = _checksum(body)
    if path.exists() and _unchanged(path, body):
        return False
    _write(path, name, body)
    return True


def _matrix(src: str, where: str, data: Any, shape: tuple[int | None, int | None]) -> np.ndarray:
    try:
        a = np.array(data, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(src, where, "expected a matrix of numbers") from None
    if a.ndim != 2 or any(s is not None and a.shape[i] != s for i, s in enumerate(shape)):
        raise ConfigError(src, where, f"expected a matrix of shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(src, where, "contains non-finite numbers")
    return a


def _abcd(src: str, where: str, m: dict[str, Any]
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A single-input single-output realisation's A, B, C, D from `m` (at `where` in `src`),
    each checked for its shape: n x n, n x 1, 1 x n, 1 x 1 with n the rows of A."""
    n = len(m["A"])
    return (_matrix(src, f"{where}.A", m["A"], (n, n)), _matrix(src, f"{where}.B", m["B"], (n, 1)),
            _matrix(src, f"{where}.C", m["C"], (1, n)), _matrix(src, f"{where}.D", m["D"], (1, 1)))


def _redo(name: str) -> str:
    return f"run `vo2rig design --controller {name}` to (re)create it"


def _checked_file(path: Path, name: str, fmt: str, expect: dict[str, str],
                  sections: tuple[str, ...], checksum: Callable[[dict[str, Any]], str],
                  ) -> dict[str, Any]:
    """A saved controller's body after the checks every kind of file gets: a mapping of the
    format `fmt`, the keys of `expect` with those values, each of `sections` a mapping, and
    `checksum_sha256` matching `checksum(body)`. Each problem raises ConfigError naming the
    file and how to fix it."""
    src = str(path)
    redo = _redo(name)
    body, _ = read_yaml(path, missing=f"no saved controller {name!r}; {redo}")
    if not isinstance(body, dict):
        raise ConfigError(src, "", f"not a controller file (expected a mapping); {redo}")
    if body.get("format") != fmt:
        raise ConfigError(src, "format", f"expected {fmt!r}, got {body.get('format')!r}")
    for key, value in expect.items():
        if body.get(key) != value:
            raise ConfigError(src, key, f"expected {value!r}, got {body.get(key)!r}")
    for key in sections:
        if not isinstance(body.get(key), dict):
            raise ConfigError(src, key, f"missing or not a mapping; {redo}")
    try:
        ok = body.get("checksum_sha256") == checksum(body)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(src, "checksum_sha256", f"does not match the contents (edited or "
                          f"damaged file); {redo}")
    return body


def load_controller(
    path: Path,
    name: str,
    cfg: ControlConfig,
    dt_s: float,
) -> tuple[StateSpace, DiscreteController, dict[str, Any]]:
    """(continuous, discrete, provenance) from a saved file, checked against `cfg` and `dt_s`.

    Every problem raises ConfigError naming the file and saying how to fix it.
    """
    src = str(path)
    redo = _redo(name)
    body = _checked_file(path, name, FORMAT, {"controller": name},
                         ("provenance", "continuous", "discrete"), _checksum)
    c, d, prov = body["continuous"], body["discrete"], body["provenance"]
    try:
        cont = StateSpace.of(*_abcd(src, "continuous", c))
        disc = DiscreteController.of(
            *_abcd(src, "discrete", d),
            float(d["sample_time_s"]),
            str(d["method"]),
            [complex(re, im) for re, im in d.get("residualised_poles_rad_s", [])],
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(src, "", f"malformed controller file ({exc!r}); {redo}") from None
    if not math.isclose(disc.sample_time_s, dt_s, rel_tol=1e-9, abs_tol=1e-12):
        raise ConfigError(
            src, "discrete.sample_time_s",
            f"built for {disc.sample_time_s:g} s, but the loop runs at {dt_s:g} s; {redo}",
        )
    if disc.method != cfg.discretisation.method:
        raise ConfigError(
            src, "discrete.method",
            f"discretised by {disc.method!r}, config asks for "
            f"{cfg.discretisation.method!r}; {redo}",
        )
    if prov.get("design_fingerprint") != design_fingerprint(cfg, name):
        raise ConfigError(
            src, "provenance.design_fingerprint",
            f"synthesised from a different design config (control.model, weights or "
            f"synthesis options changed since); {redo}",
        )
    if prov.get("residualise_above_rad_s") != cfg.discretisation.residualise_above_rad_s:
        raise ConfigError(
            src, "provenance.residualise_above_rad_s",
            f"discretised with a different residualisation threshold; {redo}",
        )
    if np.max(np.abs(disc.poles()), initial=0.0) > 1.0 + 1e-9:
        raise ConfigError(src, "discrete.A", f"the saved controller is unstable; {redo}")
    return cont, disc, prov


# -- the cascade controller (`vo2rig.control.cascade`): format vo2rig-controller/2 ----------

CASCADE_FORMAT = "vo2rig-controller/2"


def hysteresis_fingerprint(params: Any) -> str:
    """sha256 of a hysteresis model's numbers (`HysteresisParams`), as written."""
    plain = {k: ([canonical(v) for v in val] if isinstance(val, tuple) else
                 (canonical(val) if isinstance(val, float) else val))
             for k, val in to_plain(params).items()}
    return hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest()


def cascade_fingerprint(cfg: ControlConfig, dt_s: float, hysteresis_sha: str) -> str:
    """sha256 of what a cascade design depends on: stage model, map, settings, hysteresis."""
    parts = {
        "controller": "cascade",
        "model": to_plain(cfg.model),
        "peltier": to_plain(cfg.feedforward.peltier),
        "cascade": to_plain(cfg.cascade),
        "limits": to_plain(cfg.limits),
        "sample_time_s": dt_s,
        "hysteresis": hysteresis_sha,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def _cascade_checksum(body: dict[str, Any]) -> str:
    keyed = {k: body[k] for k in ("controller", "law", "gains", "hysteresis")}
    return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()


def save_cascade(path: Path, gains: Any, hysteresis: Any, provenance: dict[str, Any]) -> bool:
    """Write a cascade controller file atomically; False (untouched) if it holds this one."""
    hyst = {k: ([canonical(v) for v in val] if isinstance(val, tuple) else
                (canonical(val) if isinstance(val, float) else val))
            for k, val in to_plain(hysteresis).items()}
    body: dict[str, Any] = {
        "format": CASCADE_FORMAT,
        "controller": "cascade",
        "law": "cascade",
        "provenance": {
            "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            **provenance,
        },
        "gains": {k: (canonical(v) if isinstance(v, float) else v)
                  for k, v in to_plain(gains).items()},
        "hysteresis": hyst,
    }
    body["checksum_sha256"] = _cascade_checksum(body)
    if path.exists() and _unchanged_cascade(path, body):
        return False
    _write(path, "cascade", body)
    return True


def _unchanged_cascade(path: Path, body: dict[str, Any]) -> bool:
    """True if `path` already holds this cascade (its date and software aside)."""
    old = _saved(path)
    return old is not None and _same({**old, "provenance": _lasting_provenance(old)},
                                     {**body, "provenance": _lasting_provenance(body)})


def load_cascade(path: Path, cfg: ControlConfig, dt_s: float,
                 hysteresis_sha: str | None) -> tuple[Any, Any, dict[str, Any]]:
    """(CascadeGains, HysteresisParams, provenance) from a saved file, checked against `cfg`.

    `hysteresis_sha`: the fingerprint of the calibration's hysteresis model the rig has now
    (None: no model with one); a file designed from another calibration is refused.
    """

    src = str(path)
    redo = _redo("cascade")
    body = _checked_file(path, "cascade", CASCADE_FORMAT,
                         {"controller": "cascade", "law": "cascade"},
                         ("provenance", "gains", "hysteresis"), _cascade_checksum)
    g, h, prov = body["gains"], body["hysteresis"], body["provenance"]
    try:
        gkw: dict[str, Any] = {k: (int(v) if k in ("dead_ticks", "preview_extra") else float(v))
                               for k, v in g.items()}
        hkw: dict[str, Any] = {k: (tuple(float(x) for x in v) if isinstance(v, list) else
                                   (int(v) if k == "cells" else float(v)))
                               for k, v in h.items()}
        gains = CascadeGains(**gkw)
        hyst = HysteresisParams(**hkw)
    except (TypeError, ValueError) as exc:
        raise ConfigError(src, "", f"malformed controller file ({exc}); {redo}") from None
    values = [*hyst.masses_um, *hyst.table_um, *(float(v) for v in g.values())]
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(src, "", f"contains non-finite numbers; {redo}")
    if not math.isclose(gains.sample_time_s, dt_s, rel_tol=1e-9, abs_tol=1e-12):
        raise ConfigError(src, "gains.sample_time_s",
                          f"built for {gains.sample_time_s:g} s, but the loop runs at "
                          f"{dt_s:g} s; {redo}")
    if hysteresis_sha is None:
        raise ConfigError(src, "provenance.hysteresis_sha256",
                          "the self-sensing model file has no deflection-temperature hysteresis "
                          "model: run `vo2rig calibrate`, then `vo2rig design --controller "
                          "cascade`")
    if prov.get("hysteresis_sha256") != hysteresis_sha:
        raise ConfigError(src, "provenance.hysteresis_sha256",
                          f"designed from another calibration than the rig's model file; {redo}")
    if prov.get("design_fingerprint") != cascade_fingerprint(cfg, dt_s, hysteresis_sha):
        raise ConfigError(src, "provenance.design_fingerprint",
                          f"designed from a different config (control.model, "
                          f"feedforward.peltier, cascade or limits changed since); {redo}")
    return gains, hyst, prov
