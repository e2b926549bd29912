"""Every exception class vo2rig defines derives from `vo2rig.errors.Vo2rigError`.

Read from the source (importing every module would cost seconds, parsing every file one or
two): the class statements' headers only. A class is an exception if
a base is a builtin exception, a name ending in Error or Exception (another package's, such
as yaml's), or another exception class of vo2rig's; it is rooted if a base is `Vo2rigError`
or a rooted class. A name two modules define is rooted only if both of them are.
"""

from __future__ import annotations

import ast
import builtins
import re
import warnings
from collections import defaultdict
from pathlib import Path

import pytest

import vo2rig
from vo2rig.errors import Vo2rigError

PACKAGE = Path(vo2rig.__file__).parent
BUILTIN = {n for n, v in vars(builtins).items() if isinstance(v, type) and
           issubclass(v, BaseException)}
PER_INSTANCE_CODE = {"ProtocolError", "ClientError", "Refused", "RigError"}


def _base_name(node: ast.expr) -> str:
    return node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")


_HEADER = re.compile(r"^([ \t]*)class\s+(\w+)\s*(\([^:]*?\))?\s*:", re.M | re.S)


def _classes(src: str) -> list[tuple[str, list[str], bool]]:
    """(name, base names, sets `code` at its body's first level) of each class statement."""
    out = []
    for m in _HEADER.finditer(src):
        indent, name, bases = m.group(1), m.group(2), m.group(3) or "()"
        call = ast.parse("f" + re.sub(r"#[^\n]*", "", bases)).body[0]
        assert isinstance(call, ast.Expr) and isinstance(call.value, ast.Call)
        names = [_base_name(b.value if isinstance(b, ast.Starred) else b)
                 for b in call.value.args]
        body = src[m.end():]
        end = re.search(rf"^(?!{indent}[ \t]|[ \t]*$)", body, re.M)
        body = body[:end.start()] if end else body
        first = re.findall(r"^([ \t]+)\S", body, re.M)
        level = min(first, key=len) if first else ""
        sets_code = re.search(rf"^{level}code\s*(?::[^=\n]*)?=", body, re.M) is not None
        out.append((name, names, sets_code))
    return out


def exception_classes(sources: dict[str, str]) -> dict[str, dict[str, object]]:
    """`file:Class` -> {"rooted": bool, "code": bool (sets `code` in its body)}."""
    classes = {f"{f}:{name}": (name, bases, code) for f, src in sources.items()
               for name, bases, code in _classes(src)}
    by_name = defaultdict(list)
    for key, (name, _, _) in classes.items():
        by_name[name].append(key)
    memo: dict[str, tuple[bool, bool]] = {}

    def judge(key: str) -> tuple[bool, bool]:  # (is an exception, is rooted)
        if key not in memo:
            memo[key] = (False, False)  # a cycle of names judges nothing
            is_exc = rooted = False
            for base in classes[key][1]:
                if base == "Vo2rigError":
                    is_exc = rooted = True
                elif base in by_name:
                    verdicts = [judge(k) for k in by_name[base]]
                    is_exc |= any(e for e, _ in verdicts)
                    rooted |= all(r for _, r in verdicts) and any(e for e, _ in verdicts)
                elif base in BUILTIN or base.endswith(("Error", "Exception")):
                    is_exc = True
            memo[key] = (is_exc, rooted)
        return memo[key]

    return {key: {"rooted": judge(key)[1], "code": classes[key][2]}
            for key in classes if judge(key)[0]}


def test_every_vo2rig_exception_derives_from_the_root_and_names_its_code() -> None:
    sources = {str(p.relative_to(PACKAGE)): p.read_text() for p in PACKAGE.rglob("*.py")}
    found = exception_classes(sources)
    assert len(found) >= 30  # the walk reached the packages
    assert [k for k, v in found.items() if not v["rooted"] and k != "errors.py:Vo2rigError"] \
        == []
    # each names its kind in one word (`code`), or takes the daemon's per instance
    assert [k for k, v in found.items() if not v["code"] and
            k.split(":")[1] not in PER_INSTANCE_CODE] == []


def test_the_check_finds_an_unrooted_exception() -> None:
    found = exception_classes({
        "a.py": "class Vo2rigError(Exception):\n    code = 'error'\n"
                "class Good(Vo2rigError, ValueError):\n    code = 'good'\n"
                "class Twice(ValueError): pass\n",
        "b.py": "class Twice(Vo2rigError): pass\nclass Child(Twice): pass\n"
                "class Stray(RuntimeError): pass\nclass Yaml(yaml.MarkedYAMLError): pass\n"
                "class NotAnError(dict): pass\n"})
    assert {k for k, v in found.items() if not v["rooted"]} == {
        "a.py:Vo2rigError", "a.py:Twice", "b.py:Child", "b.py:Stray", "b.py:Yaml"}
    assert "b.py:NotAnError" not in found and found["a.py:Good"]["code"]


def test_the_builtin_bases_callers_catch_are_kept() -> None:
    from vo2rig.config.schema import ConfigError
    from vo2rig.drivers.base import DriverError

    assert issubclass(ConfigError, ValueError) and issubclass(DriverError, RuntimeError)
    assert issubclass(ConfigError, Vo2rigError) and issubclass(DriverError, Vo2rigError)
    assert ConfigError("rig.yaml", "loop.period_s", "too small").code == "invalid_parameter"


def test_the_record_errors_say_which_way_they_failed() -> None:
    from vo2rig.recording import RecordWriteError

    assert RecordWriteError.code == "record_io" and vo2rig.RecordUnreadable.code == "bad_record"
    assert not issubclass(RecordWriteError, vo2rig.RecordUnreadable)
    with pytest.warns(DeprecationWarning, match="RecordError is deprecated"):
        assert vo2rig.RecordError is vo2rig.RecordUnreadable
    assert "RecordError" not in vo2rig.__all__ and "Vo2rigError" in vo2rig.__all__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert issubclass(vo2rig.RigError, vo2rig.Vo2rigError)


def test_errors_cross_a_process_boundary_intact() -> None:
    """A worker process's failure (`vo2rig reproduce --workers`) is re-raised in the parent:
    pickled there and back, whatever the class's constructor takes."""
    import pickle

    from vo2rig.api.errors import RigError
    from vo2rig.config.schema import ConfigError

    config = ConfigError("rig.yaml", "loop.period_s", "too small")
    rig = RigError("no daemon", code="daemon_down")
    for exc in (config, rig):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc)
        assert back.__dict__ == exc.__dict__ and back.code == exc.code
    assert pickle.loads(pickle.dumps(config)).path == "loop.period_s"
