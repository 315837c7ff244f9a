"""A layout study's variants: the product of the varied workcell values (``--vary KEY=V1,V2``), each
written as a workcell file of its own (so that it can be planned, checked or hashed as any other).

Syntax of ``--vary``: ``KEY=V1,V2,...`` with KEY a dotted key of the workcell file
(``bench.pitch_mm``, ``fixture.agents``); a key whose value is a vector takes vectors separated by
``;`` with their components by ``,``: ``robot.base_position_mm=1250,550,2900;1300,550,2900``.
Values keep the file's types (an integer stays an integer). A varied ``bench.pitch_mm`` carries
``fixture.base_side_mm`` with it (an agent's legs dock on adjacent pins, so the workcell requires
the two equal) unless that key is varied too.
"""

from __future__ import annotations

import copy
import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from coordplan.atomic import write_atomic
from coordplan.errors import ProblemError

#: Keys that follow a varied key (the workcell's rules tie them), unless varied themselves.
FOLLOWERS = {"bench.pitch_mm": ("fixture.base_side_mm",)}


@dataclass(frozen=True)
class Vary:
    """One varied key and its values (as the workcell file holds them)."""

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Variant:
    """One combination of varied values.

    Attributes:
        name: Folder and row name (``v1``, ``v2``, ...; ``given`` for the workcell as given).
        values: Key to value, in the order of the ``--vary`` options.
        workcell: Its workcell file [path].
        given: The workcell as given (every varied key at its given value).
    """

    name: str
    values: tuple[tuple[str, Any], ...]
    workcell: str
    given: bool

    @property
    def label(self) -> str:
        """``key=value, ...`` (vectors as [a, b, c])."""
        return ", ".join(f"{k}={_show(v)}" for k, v in self.values) or "as given"

    def changes_robot(self) -> bool:
        """Whether it moves the robot or changes it (a reachability map of its own)."""
        return any(k.startswith("robot.") for k, _ in self.values)


def _show(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _lookup(data: dict[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ProblemError(f"--vary {key}", None, "no such key in the workcell file")
        node = node[part]
    return node


def _assign(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        node = node[part]
    node[parts[-1]] = value


def _number(text: str, like: Any, key: str) -> Any:
    t = text.strip()
    try:
        if isinstance(like, bool):
            if t.lower() not in ("true", "false"):
                raise ValueError(t)
            return t.lower() == "true"
        if isinstance(like, int):
            return int(t)
        if isinstance(like, float):
            return float(t)
    except ValueError:
        raise ProblemError(f"--vary {key}", t, f"expected a {type(like).__name__}") from None
    if isinstance(like, str):
        return t
    raise ProblemError(f"--vary {key}", t, "only numbers, vectors of numbers, booleans and strings can be varied")


def parse_vary(option: str, workcell_data: dict[str, Any]) -> Vary:
    """Parse one ``--vary KEY=V1,V2`` against the workcell file's data (module docstring).

    Raises:
        ProblemError: no ``=``, an unknown key, a value of the wrong type or length, no values.
    """
    if "=" not in option:
        raise ProblemError("--vary", option, "expected KEY=V1,V2,...")
    key, text = (s.strip() for s in option.split("=", 1))
    like = _lookup(workcell_data, key)
    if isinstance(like, list):
        if not like or isinstance(like[0], (list, dict)):
            raise ProblemError(f"--vary {key}", text, "only vectors of numbers can be varied")
        values: list[Any] = []
        for vec in (v for v in text.split(";") if v.strip()):
            comps = [c for c in vec.split(",")]
            if len(comps) != len(like):
                raise ProblemError(f"--vary {key}", vec, f"expected {len(like)} components separated by ','"
                                   " (vectors separated by ';')")
            values.append([_number(c, like[i], key) for i, c in enumerate(comps)])
    else:
        values = [_number(v, like, key) for v in text.split(",") if v.strip()]
    if not values:
        raise ProblemError(f"--vary {key}", text, "no values")
    return Vary(key, tuple(values))


def _absolute_files(data: dict[str, Any], base: Path) -> None:
    sheet = data.get("sheet")
    if isinstance(sheet, dict) and isinstance(sheet.get("mesh"), str):
        sheet["mesh"] = str((base / sheet["mesh"]).resolve())


def make_variants(workcell: Path, options: list[str], out_dir: Path) -> list[Variant]:
    """Every combination of the ``--vary`` options, and the workcell as given (when no combination
    is), each validated and written to ``out_dir/variants/<name>/workcell.toml``.

    Raises:
        ProblemError: a bad option, or a combination whose workcell is not valid (naming the
            variant and the field).
    """
    from coordplan.problem.loading import workcell_from_dict

    workcell = Path(workcell)
    try:
        base = tomllib.loads(workcell.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemError("workcell", str(workcell), f"cannot be read: {exc}", str(workcell)) from None
    _absolute_files(base, workcell.parent)
    varies = [parse_vary(o, base) for o in options]
    keys = [v.key for v in varies]
    if len(set(keys)) != len(keys):
        raise ProblemError("--vary", keys, "a key is varied twice")
    given_values = tuple((v.key, _lookup(base, v.key)) for v in varies)
    combos = [tuple(zip(keys, c)) for c in itertools.product(*(v.values for v in varies))]
    if given_values not in combos:
        combos.insert(0, given_values)
    out: list[Variant] = []
    numbered = 0
    for combo in combos:
        data = copy.deepcopy(base)
        for key, value in combo:
            _assign(data, key, value)
            for follower in FOLLOWERS.get(key, ()):
                if follower not in keys:
                    _assign(data, follower, value)
        given = combo == given_values
        if not given:
            numbered += 1
        name = "given" if given else f"v{numbered}"
        label = ", ".join(f"{key}={_show(v)}" for key, v in combo)
        try:
            workcell_from_dict(data, workcell.parent)
        except ProblemError as exc:
            raise ProblemError(exc.field, exc.value, f"{exc.reason} (variant {label})", str(workcell)) from None
        data["name"] = f"{base.get('name', 'workcell')} {name}"
        path = out_dir / "variants" / name / "workcell.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        text = f"# coordplan study variant {name}: {label or 'as given'} (from {workcell.resolve()})\n" + tomli_w.dumps(data)
        if not path.exists() or path.read_text() != text:  # unchanged files keep their jobs' hashes valid
            write_atomic(path, text)
        out.append(Variant(name, combo, str(path.resolve()), given))
    return out


__all__ = ["Variant", "Vary", "make_variants", "parse_vary"]
