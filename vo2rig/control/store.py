"""Saved synthesised controllers: `config/controllers/<name>.yaml`.

`vo2rig design` writes one file per synthesised controller: the continuous
controller, its difference equations at the loop period, and provenance
(weights, gamma, method, date, software). The daemon only loads the numbers,
and refuses a file that does not fit the running config: wrong format or
name, damaged numbers (a checksum covers them), a different sample time or
discretisation, or a design config (model, weights, synthesis options) that
changed since the file was written.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, to_plain
from vo2rig.control.config import ControlConfig
from vo2rig.control.lti import DiscreteController, StateSpace

FORMAT = "vo2rig-controller/1"


def controller_path(
    cfg: ControlConfig, name: str, controllers_dir: str | Path | None = None
) -> Path:
    base = cfg.controllers_dir if controllers_dir is None else controllers_dir
    return Path(base) / f"{name}.yaml"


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


def _mat(a: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(a)]


def _roots(r: np.ndarray) -> list[list[float]]:
    return [[float(complex(x).real), float(complex(x).imag)] for x in r]


def _checksum(body: dict[str, Any]) -> str:
    keyed = {k: body[k] for k in ("controller", "continuous", "discrete")}
    return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()


def save_controller(
    path: Path,
    name: str,
    cont: StateSpace,
    disc: DiscreteController,
    provenance: dict[str, Any],
) -> None:
    """Write the controller file atomically (a reader never sees half a file)."""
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
            "A": _mat(cont.A), "B": _mat(cont.B), "C": _mat(cont.C), "D": _mat(cont.D),
            "zeros_rad_s": _roots(np.atleast_1d(z)),
            "poles_rad_s": _roots(np.atleast_1d(p)),
            "zpk_gain": float(np.real(k)),
        },
        "discrete": {
            "method": disc.method,
            "sample_time_s": disc.sample_time_s,
            "residualised_poles_rad_s": _roots(np.asarray(disc.residualised_poles_rad_s)),
            "A": _mat(disc.A), "B": _mat(disc.B), "C": _mat(disc.C), "D": _mat(disc.D),
            "num": [float(v) for v in num],
            "den": [float(v) for v in den],
        },
    }
    body["checksum_sha256"] = _checksum(body)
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
    redo = f"run `vo2rig design --controller {name}` to (re)create it"
    body, _ = read_yaml(path, missing=f"no saved controller {name!r}; {redo}")
    if not isinstance(body, dict):
        raise ConfigError(src, "", f"not a controller file (expected a mapping); {redo}")
    if body.get("format") != FORMAT:
        raise ConfigError(src, "format", f"expected {FORMAT!r}, got {body.get('format')!r}")
    if body.get("controller") != name:
        raise ConfigError(src, "controller", f"expected {name!r}, got {body.get('controller')!r}")
    for key in ("provenance", "continuous", "discrete"):
        if not isinstance(body.get(key), dict):
            raise ConfigError(src, key, f"missing or not a mapping; {redo}")
    try:
        ok = body.get("checksum_sha256") == _checksum(body)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(src, "checksum_sha256", f"does not match the contents (edited or "
                          f"damaged file); {redo}")
    c, d, prov = body["continuous"], body["discrete"], body["provenance"]
    try:
        n = len(c["A"])
        cont = StateSpace.of(
            _matrix(src, "continuous.A", c["A"], (n, n)),
            _matrix(src, "continuous.B", c["B"], (n, 1)),
            _matrix(src, "continuous.C", c["C"], (1, n)),
            _matrix(src, "continuous.D", c["D"], (1, 1)),
        )
        nd = len(d["A"])
        disc = DiscreteController.of(
            _matrix(src, "discrete.A", d["A"], (nd, nd)),
            _matrix(src, "discrete.B", d["B"], (nd, 1)),
            _matrix(src, "discrete.C", d["C"], (1, nd)),
            _matrix(src, "discrete.D", d["D"], (1, 1)),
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
