"""The tool model: the attachment's CAD landmarks and grooves in the end-effector frame (mm).

Tool files (TOML, or JSON with the same structure)::

    name = "tms_holder"           # optional
    units = "mm"                  # "mm" or "m"; coordinates are converted to mm
    [flange]                      # optional: Liu et al. eq. (1), landmarks "L1", "L2", ...
    radius = 50.0
    angles_deg = [0.0, 22.5, ...]
    heights = [0.0, 15.0, ...]
    [landmarks]                   # optional: more named points
    tip = [0.0, 0.0, 120.0]
    [grooves]                     # optional: straight grooves, traced start -> end
    G1 = { start = "L1", end = "L2" }            # ends may name a landmark ...
    G2 = { start = [1.0, 2.0, 3.0], end = [4.0, 5.0, 6.0] }   # ... or give coordinates
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gbec import _core
from gbec._arrays import as_float_array, as_mapping
from gbec._atomic import atomic_write
from gbec._textio import read_utf8
from gbec.errors import InputError

__all__ = ["Tool"]

_UNIT_SCALE = {"mm": 1.0, "m": 1000.0}
_TOP_KEYS = {"name", "units", "flange", "landmarks", "grooves"}


def _xyz(value: ArrayLike, what: str) -> np.ndarray:
    try:
        a = as_float_array(value, what)
    except ValueError:
        raise ValueError(f"{what} must be 3 numbers, got {value!r}") from None
    if a.shape != (3,):
        raise ValueError(f"{what} must be 3 numbers [x, y, z], got shape {a.shape}")
    return a


class Tool:
    """CAD model of a flange attachment in the end-effector frame, millimetres.

    Parameters
    ----------
    landmarks : mapping of str to (3,) array_like, optional
        Named points, e.g. divots or groove ends.
    grooves : mapping of str to (start, end), optional
        Named straight grooves. ``start``/``end`` are (3,) points or the name of a landmark.
        A trace is expected to run from ``start`` to ``end``.
    name : str, optional

    Raises
    ------
    ValueError
        Duplicate or empty names, non-finite values, zero-length grooves, an end naming an
        unknown landmark, or fewer than 3 non-collinear points overall.
    """

    def __init__(
        self,
        landmarks: Mapping[str, ArrayLike] | None = None,
        grooves: Mapping[str, tuple[ArrayLike | str, ArrayLike | str]] | None = None,
        name: str = "",
    ) -> None:
        lms = [(str(k), _xyz(v, f"landmark '{k}'")) for k, v in as_mapping(landmarks, "landmarks").items()]
        self._init(lms, self._resolve_grooves(as_mapping(grooves, "grooves"), dict(lms)), name)

    def _init(self, landmarks: list, grooves: list, name: str) -> None:
        self._model = _core.ToolModel(landmarks, grooves, name)

    @staticmethod
    def _resolve_grooves(grooves: Mapping[str, Any], landmarks: Mapping[str, np.ndarray]) -> list:
        out = []
        for gname, ends in grooves.items():
            if isinstance(ends, Mapping):
                ends = (ends.get("start"), ends.get("end"))
            if not isinstance(ends, (tuple, list)) or len(ends) != 2:
                raise ValueError(f"groove '{gname}' must be (start, end), got {ends!r}")
            pts = []
            for label, end in zip(("start", "end"), ends):
                if isinstance(end, str):
                    if end not in landmarks:
                        known = ", ".join(landmarks) or "(none)"
                        raise ValueError(
                            f"groove '{gname}' {label} names landmark '{end}', which the tool "
                            f"lacks; its landmarks are: {known}"
                        )
                    pts.append(landmarks[end])
                else:
                    pts.append(_xyz(end, f"groove '{gname}' {label}"))
            out.append((str(gname), pts[0], pts[1]))
        return out

    @classmethod
    def circular_flange(
        cls,
        radius: float,
        thetas_deg: Sequence[float],
        heights: Sequence[float],
        grooves: Mapping[str, tuple[ArrayLike | str, ArrayLike | str]] | None = None,
        landmarks: Mapping[str, ArrayLike] | None = None,
        name: str = "",
    ) -> Tool:
        """Liu et al. eq. (1): landmark ``L{i+1}`` at ``(r cos θ_i, r sin θ_i, h_i)``.

        Parameters
        ----------
        radius : float
            Flange radius r, mm (> 0).
        thetas_deg : sequence of float
            Angles θ_i about the end-effector z axis, from x, degrees.
        heights : sequence of float
            Heights h_i along z, mm; one per angle.
        grooves : mapping, optional
            Grooves as in :class:`Tool`; ends may name the generated landmarks ("L1", ...).
        landmarks : mapping, optional
            Extra named points.
        """
        r = as_float_array(radius, "radius")
        if r.shape != ():
            raise ValueError(f"radius must be one number (mm), got shape {r.shape}")
        angles = as_float_array(thetas_deg, "thetas_deg")
        hs = as_float_array(heights, "heights")
        for arr, what in ((angles, "thetas_deg"), (hs, "heights")):
            if arr.ndim != 1:
                raise ValueError(f"{what} must be a sequence of numbers, got shape {arr.shape}")
        base = _core.ToolModel.circular_flange(float(r), angles.tolist(), hs.tolist(), [], "")
        lms = [(n, np.asarray(p)) for n, p in base.landmarks]
        lms += [(str(k), _xyz(v, f"landmark '{k}'")) for k, v in as_mapping(landmarks, "landmarks").items()]
        tool = cls.__new__(cls)
        tool._init(lms, cls._resolve_grooves(as_mapping(grooves, "grooves"), dict(lms)), name)
        return tool

    # -- accessors ---------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self._model.name

    @property
    def landmarks(self) -> dict[str, np.ndarray]:
        """``{name: (3,) position}`` in the end-effector frame, mm, in file order."""
        return {n: np.array(p) for n, p in self._model.landmarks}

    @property
    def grooves(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{name: (start, end)}`` in the end-effector frame, mm, in file order."""
        return {n: (np.array(a), np.array(b)) for n, a, b in self._model.grooves}

    def __repr__(self) -> str:
        return f"Tool(name={self.name!r}, landmarks={len(self._model.landmarks)}, grooves={len(self._model.grooves)})"

    # -- files -------------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Tool:
        """Read a tool file (TOML, or JSON by the ``.json`` suffix); see the module docstring.

        Raises
        ------
        gbec.InputError
            Unreadable file, syntax error (with its line) or invalid content (with its key).
        """
        path = Path(path)
        try:
            text = read_utf8(path, "tool file")
        except OSError as e:
            raise InputError(path, f"cannot read tool file: {e.strerror}") from None
        try:
            if path.suffix.lower() == ".json":
                data = json.loads(text)
            else:
                data = tomllib.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(path, f"invalid JSON: {e.msg}", line=e.lineno) from None
        except tomllib.TOMLDecodeError as e:
            line = None
            msg = str(e)
            if "(at line " in msg:
                try:
                    line = int(msg.split("(at line ")[1].split(",")[0])
                except ValueError:
                    line = None
                msg = msg.split(" (at line ")[0]
            elif msg.endswith("(at end of document)"):
                line = max(1, len(text.splitlines()))
                msg = msg.replace(" (at end of document)", " at the end of the file")
            raise InputError(path, f"invalid TOML: {msg}", line=line) from None
        try:
            return cls.from_dict(data)
        except InputError:
            raise
        except ValueError as e:
            line = _locate(text, str(e)) if path.suffix.lower() != ".json" else None
            raise InputError(path, str(e), line=line) from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Tool:
        """Build a tool from the parsed structure of a tool file."""
        if not isinstance(data, Mapping):
            raise ValueError("a tool file must hold a table of keys")
        unknown = set(data) - _TOP_KEYS
        if unknown:
            raise ValueError(
                f"unknown key(s) {', '.join(sorted(unknown))}; a tool file has: {', '.join(sorted(_TOP_KEYS))}"
            )
        units = data.get("units", "mm")
        if units not in _UNIT_SCALE:
            raise ValueError(f"units must be 'mm' or 'm', got {units!r}")
        scale = _UNIT_SCALE[units]
        name = str(data.get("name", ""))

        def scaled(v: Any, what: str) -> Any:
            return v if isinstance(v, str) else _xyz(v, what) * scale

        landmarks = data.get("landmarks", {}) or {}
        grooves = data.get("grooves", {}) or {}
        if not isinstance(landmarks, Mapping):
            raise ValueError("[landmarks] must be a table of name = [x, y, z]")
        if not isinstance(grooves, Mapping):
            raise ValueError("[grooves] must be a table of name = { start = ..., end = ... }")
        lm = {str(k): scaled(v, f"landmarks.{k}") for k, v in landmarks.items()}
        gr = {}
        for k, v in grooves.items():
            if not isinstance(v, Mapping) or set(v) != {"start", "end"}:
                raise ValueError(f"grooves.{k} must be {{ start = ..., end = ... }}, got {v!r}")
            gr[str(k)] = (scaled(v["start"], f"grooves.{k}.start"), scaled(v["end"], f"grooves.{k}.end"))
        if "flange" in data:
            fl = data["flange"]
            if not isinstance(fl, Mapping) or set(fl) != {"radius", "angles_deg", "heights"}:
                raise ValueError("[flange] must have exactly: radius, angles_deg, heights")
            try:
                radius = float(fl["radius"]) * scale
                thetas = [float(t) for t in fl["angles_deg"]]
                heights = [float(h) * scale for h in fl["heights"]]
            except (TypeError, ValueError):
                raise ValueError("[flange] radius must be a number, angles_deg and heights lists of numbers") from None
            return cls.circular_flange(radius, thetas, heights, grooves=gr, landmarks=lm, name=name)
        return cls(landmarks=lm, grooves=gr, name=name)

    def to_dict(self) -> dict[str, Any]:
        """The tool as a tool-file structure (explicit coordinates, mm)."""
        d: dict[str, Any] = {"units": "mm"}
        if self.name:
            d["name"] = self.name
        d["landmarks"] = {n: [float(x) for x in p] for n, p in self.landmarks.items()}
        d["grooves"] = {
            n: {"start": [float(x) for x in a], "end": [float(x) for x in b]} for n, (a, b) in self.grooves.items()
        }
        return d

    def to_file(self, path: str | os.PathLike) -> None:
        """Write the tool as TOML (or JSON for a ``.json`` suffix), atomically (temp file + rename)."""
        path = Path(path)
        d = self.to_dict()
        if path.suffix.lower() == ".json":
            text = json.dumps(d, indent=2) + "\n"
        else:
            text = _to_toml(d)
        atomic_write(path, text)


def _line_of(text: str, section: str | None, key: str | None) -> int | None:
    """1-based line of ``key = ...`` inside ``[section]`` (top level for None), or of the
    section header when ``key`` is None; None when not found."""
    current: str | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        m = re.fullmatch(r"\[\s*([^\]]+?)\s*\]", line)
        if m:
            current = m.group(1).strip().strip('"')
            if key is None and current == section:
                return lineno
            continue
        if key is not None and current == section:
            m = re.match(r'\s*("?)([^"=]+?)\1\s*=', line)
            if m and m.group(2).strip() == key:
                return lineno
    return None


def _locate(text: str, message: str) -> int | None:
    """Best line for a validation message of Tool.from_dict or the C++ tool model."""
    candidates: list[tuple[str | None, str | None]] = []
    m = re.search(r"\b(landmarks|grooves)\.([^\s.,;:]+)", message)
    if m:
        candidates.append((m.group(1), m.group(2)))
    m = re.search(r"\bgroove '([^']+)'", message)
    if m:
        candidates.append(("grooves", m.group(1)))
    m = re.search(r"\blandmark '([^']+)'", message)
    if m:
        candidates += [("landmarks", m.group(1)), ("flange", None)]
    m = re.search(r"the name '([^']+)' is used twice", message)
    if m:
        candidates += [("grooves", m.group(1)), ("landmarks", m.group(1))]
    m = re.search(r"unknown key\(s\) ([^;,\s]+)", message)
    if m:
        candidates.append((None, m.group(1)))
    m = re.search(r"\[(flange|landmarks|grooves)\]", message)
    if m:
        candidates.append((m.group(1), None))
    if message.startswith("units"):
        candidates.append((None, "units"))
    if "circular flange" in message:
        candidates.append(("flange", None))
    for section, key in candidates:
        line = _line_of(text, section, key)
        if line is not None:
            return line
    return None


def _toml_key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "-_" for c in k) else json.dumps(k)


def _toml_vec(v: Sequence[float]) -> str:
    for x in v:
        if not math.isfinite(x):
            raise ValueError("cannot write a non-finite coordinate")
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def _to_toml(d: Mapping[str, Any]) -> str:
    lines = ["# gbec tool file: coordinates in the end-effector frame"]
    if "name" in d:
        lines.append(f"name = {json.dumps(d['name'])}")
    lines.append(f"units = {json.dumps(d['units'])}")
    lines.append("")
    lines.append("[landmarks]")
    lines += [f"{_toml_key(n)} = {_toml_vec(p)}" for n, p in d["landmarks"].items()]
    lines.append("")
    lines.append("[grooves]")
    lines += [
        f"{_toml_key(n)} = {{ start = {_toml_vec(g['start'])}, end = {_toml_vec(g['end'])} }}"
        for n, g in d["grooves"].items()
    ]
    return "\n".join(lines) + "\n"

