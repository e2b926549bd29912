"""Reading YAML files (configs, model files, controller files) with one kind of error.

Every failure is a ConfigError naming the file: missing, unreadable, or not
valid YAML (with the line and column where the parser stopped).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from vo2rig.config.schema import ConfigError

# libyaml's safe loader when PyYAML was built with it: the same data, ten times faster
# (the self-sensing model file alone took 0.1 s of every start with the pure-Python one)
_FAST_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml(path: str | os.PathLike[str], missing: str = "file not found",
              ) -> tuple[Any, str]:
    """(parsed data, text) of a YAML file; `missing` is the message when it does not exist."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(source, "", missing) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(source, "", f"cannot read: {exc}") from None
    try:
        try:
            data = yaml.load(text, Loader=_FAST_LOADER)  # safe: SafeConstructor
        except yaml.YAMLError:
            # the pure-Python parser states the problem in the words the messages use
            data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(source, "", f"invalid YAML: {where}{problem}") from None
    return data, text
