"""A sweep's results as a Parquet table: one row per case, written atomically, read back into
the sweep's records (so an interrupted sweep can go on where it stopped).

Columns (NaN where a value does not apply or does not exist):

- ``index`` (int64), ``seed`` (int64, the case seed that ``--replay`` takes);
- the drawn parameters: ``C11 C12 C21 C22``; ``delta_kind`` (const, sin, adversarial) with
  ``d1 d2`` (const) or ``amplitude1 amplitude2 omega1 omega2 phase1 phase2`` (sin);
  ``x0_x x0_y x0_vx x0_vy``; and two derived from them for maps: ``min_eig_sym_C`` (the
  smallest eigenvalue of (C + C^T) / 2) and ``x0_norm`` (|x0|);
- how it ended: ``status``, ``message``, ``settled`` (bool);
- its figures: ``settle_2pct_s`` (NaN if it never settled within 2%), ``t_end_s``,
  ``final_norm`` (|x| at the end), ``final_ratio``, ``iae``, ``effort``, ``peak_tau``,
  ``max_w_rise`` (the largest one-step rise of W), ``saturated_fraction``;
- with ``--realism``, the knobs the case drew (NaN: that knob off): ``fault_motor`` (1-based)
  and ``fault_t_s`` (``motorK:off@T``), ``noise_p`` and ``noise_v``, ``payload_kg`` and
  ``payload_t_s``, ``model_error_pct``; the records read back hold the same ``realism`` dict.

The schema's metadata key ``clfadapt.sweep`` holds the settings (JSON): the sweep's Config,
master seed, n and loop (``single`` or ``batch``). A table is only resumed with the same
settings. Rows are sorted by index; a table written after an interruption holds the cases done
so far. Writes go to a temporary file in the same folder, then ``os.replace``: a reader (or a
sweep killed mid-write) never sees half a table.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep

__all__ = ["META_KEY", "METRICS", "PARAMS", "REALISM", "check_path", "from_table",
           "optional_columns",
           "params_columns",
           "read_table", "resume_records", "settings", "to_table", "write_table"]

META_KEY = b"clfadapt.sweep"
OPTIONAL = ("settle_x1_2pct_s", "rms_x1_mm", "max_x1_mm")  # realism / --reference sweeps
REALISM = ("fault_motor", "fault_t_s", "noise_p", "noise_v", "payload_kg", "payload_t_s",
           "model_error_pct")  # a --realism sweep's knobs
FORMAT = 1
PARAMS = ("C11", "C12", "C21", "C22", "delta_kind", "d1", "d2", "amplitude1", "amplitude2",
          "omega1", "omega2", "phase1", "phase2", "x0_x", "x0_y", "x0_vx", "x0_vy",
          "min_eig_sym_C", "x0_norm")
METRICS = sweep.METRIC_KEYS[1:]  # settle_2pct_s ... saturated_fraction (floats, NaN = None)
_NAN = math.nan


def settings(cfg: sweep.Config, n: int, seed: int, loop: str) -> dict[str, Any]:
    """What makes two runs of a sweep the same: a table is resumed only under these."""
    return {"format": FORMAT, "config": sweep.config_dict(cfg), "seed": int(seed), "n": int(n),
            "loop": loop}


def optional_columns(meta: dict[str, Any]) -> tuple[str, ...]:
    """The columns of :data:`OPTIONAL` a table of these settings has, as
    :func:`~clfadapt.experiments.sweep.simulate_case` gives them: all three with a
    ``--reference``, ``settle_x1_2pct_s`` alone with realism. From the settings, not from the
    rows: a first row without them (a case that raised, a resumed table that lost them)
    dropped them for every row."""
    cfg = meta.get("config") or {}
    if cfg.get("reference", "point") != "point":
        return OPTIONAL
    return ("settle_x1_2pct_s",) if cfg.get("realism") or cfg.get("model") else ()


def check_path(path: Path) -> None:
    """ConfigurationError if a table cannot be written at ``path``: it is a folder, a folder
    on its way is a plain file, or the nearest existing folder is not writable."""
    path = Path(path)
    if path.is_dir():
        raise ConfigurationError(f"--parquet {path}: is a folder, not a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigurationError(
                    f"--parquet {path}: {parent} is a plain file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigurationError(f"--parquet {path}: cannot write in {parent}")
            return


_AXES = "xyz"


def params_columns(m: int = 2) -> tuple[str, ...]:
    """The case's columns for an m-axis task: :data:`PARAMS` on the plane (m = 2), and on a
    3-D arm C11 ... C33 and x0_x, x0_y, x0_z, x0_vx, x0_vy, x0_vz."""
    if m == 2:
        return PARAMS
    c = tuple(f"C{i + 1}{j + 1}" for i in range(m) for j in range(m))
    x0 = tuple(f"x0_{a}" for a in _AXES[:m]) + tuple(f"x0_v{a}" for a in _AXES[:m])
    return (*c, *PARAMS[4:13], *x0, *PARAMS[17:])


def _axes(meta_or_cols: Any) -> int:
    """m of a table: 3 where it has the column C33."""
    return 3 if "C33" in meta_or_cols else 2


def _row(rec: dict[str, Any]) -> dict[str, Any]:
    p = rec["params"]
    m = len(p["C"])
    d = p["delta"]
    row: dict[str, Any] = {"index": rec["index"], "seed": rec["seed"]}
    for i in range(m):
        for j in range(m):
            row[f"C{i + 1}{j + 1}"] = p["C"][i][j]
    row["delta_kind"] = d["kind"]
    const = d["d"] if d["kind"] == "const" else (_NAN, _NAN)
    row["d1"], row["d2"] = const
    sin = d["kind"] == "sin"
    for name in ("amplitude", "omega", "phase"):
        row[f"{name}1"], row[f"{name}2"] = d[name] if sin else (_NAN, _NAN)
    for a, v in zip([f"x0_{a}" for a in _AXES[:m]] + [f"x0_v{a}" for a in _AXES[:m]],
                    p["x0"], strict=True):
        row[a] = v
    C = np.array(p["C"])
    row["min_eig_sym_C"] = float(np.linalg.eigvalsh(0.5 * (C + C.T))[0])
    row["x0_norm"] = float(np.linalg.norm(p["x0"]))
    row["status"], row["message"], row["settled"] = rec["status"], rec["message"], rec["settled"]
    for k in METRICS:
        v = rec[k]
        row[k] = _NAN if v is None else float(v)
    for k in OPTIONAL:
        if k in rec:
            row[k] = _NAN if rec[k] is None else float(rec[k])
    if "realism" in rec:
        row.update(_knob_columns(rec["realism"]))
    return row


def _knob_columns(knobs: dict[str, Any]) -> dict[str, float]:
    """The :data:`REALISM` columns of a case's drawn knobs (NaN for a knob that is off)."""
    out = dict.fromkeys(REALISM, _NAN)
    fault = knobs.get("fault")
    if fault is not None:  # motorK:off@T
        name, _, t = fault.partition(":off@")
        out["fault_motor"], out["fault_t_s"] = float(int(name[5:])), float(t)
    for key, cols in (("noise", ("noise_p", "noise_v")),
                      ("payload", ("payload_kg", "payload_t_s"))):
        if knobs.get(key) is not None:
            out[cols[0]], out[cols[1]] = (float(v) for v in knobs[key])
    if knobs.get("model_error") is not None:
        out["model_error_pct"] = float(knobs["model_error"])
    return out


def _knobs(c: dict[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`_knob_columns`: the knobs dict the sweep drew."""
    def on(k: str) -> bool:
        return not math.isnan(c[k])

    return {"fault": (f"motor{int(c['fault_motor'])}:off@{float(c['fault_t_s'])!r}"
                      if on("fault_motor") else None),
            "noise": [c["noise_p"], c["noise_v"]] if on("noise_p") else None,
            "payload": [c["payload_kg"], c["payload_t_s"]] if on("payload_kg") else None,
            "model_error": c["model_error_pct"] if on("model_error_pct") else None}


def to_table(records: Iterable[dict[str, Any]], meta: dict[str, Any]) -> Any:
    """The records (any order) as a pyarrow Table, sorted by index, with ``meta`` attached."""
    import pyarrow as pa

    optional = optional_columns(meta)
    rows = [_row(r) for r in sorted(records, key=lambda r: r["index"])]
    for row in rows:  # a case that raised has no figures of the position: NaN
        for k in optional:
            row.setdefault(k, _NAN)
    fields = [pa.field("index", pa.int64()), pa.field("seed", pa.int64())]
    cfg = meta.get("config") or {}
    m = len(cfg.get("axes", "xy")) if cfg.get("model") else 2  # the task's axes
    fields += [pa.field(k, pa.string() if k == "delta_kind" else pa.float64())
               for k in params_columns(m)]
    fields += [pa.field("status", pa.string()), pa.field("message", pa.string()),
               pa.field("settled", pa.bool_())]
    fields += [pa.field(k, pa.float64()) for k in METRICS]
    fields += [pa.field(k, pa.float64()) for k in optional]
    if cfg.get("realism"):
        for row in rows:  # a case always has its knobs (drawn before it runs)
            for k in REALISM:
                row.setdefault(k, _NAN)
        fields += [pa.field(k, pa.float64()) for k in REALISM]
    schema = pa.schema(fields, metadata={META_KEY: json.dumps(meta, sort_keys=True)})
    cols = {f.name: [r[f.name] for r in rows] for f in fields}
    return pa.Table.from_pydict(cols, schema=schema)


def _num(v: float) -> float | None:
    return None if math.isnan(v) else v


def from_table(table: Any) -> list[dict[str, Any]]:
    """The sweep records of a table (the inverse of :func:`to_table`), key for key as
    :func:`clfadapt.experiments.sweep.simulate_case` makes them."""
    cols = table.to_pydict()
    out = []
    for i in range(table.num_rows):
        c = {k: v[i] for k, v in cols.items()}
        kind = c["delta_kind"]
        if kind == "const":
            delta: dict[str, Any] = {"kind": "const", "d": [c["d1"], c["d2"]]}
        elif kind == "sin":
            delta = {"kind": "sin", "amplitude": [c["amplitude1"], c["amplitude2"]],
                     "omega": [c["omega1"], c["omega2"]], "phase": [c["phase1"], c["phase2"]]}
        else:
            delta = {"kind": kind}
        m = _axes(c)
        params = {"C": [[c[f"C{i + 1}{j + 1}"] for j in range(m)] for i in range(m)],
                  "delta": delta,
                  "x0": [c[f"x0_{a}"] for a in _AXES[:m]] + [c[f"x0_v{a}"] for a in _AXES[:m]]}
        rec = {"index": int(c["index"]), "seed": int(c["seed"]), "params": params,
               "status": c["status"], "message": c["message"], "settled": bool(c["settled"])}
        rec.update({k: _num(c[k]) for k in METRICS})
        rec.update({k: _num(c[k]) for k in OPTIONAL if k in c})
        if "fault_motor" in c:
            rec["realism"] = _knobs(c)
        out.append(rec)
    return out


def write_table(path: Path, records: Iterable[dict[str, Any]], meta: dict[str, Any]) -> None:
    """Write the table atomically (a temporary file beside it, then a rename)."""
    import pyarrow.parquet as pq

    from clfadapt.io.outputs import atomic_write

    table = to_table(records, meta)
    with atomic_write(path) as f:  # never through a link: clfadapt.io.outputs
        pq.write_table(table, f)


def read_table(path: Path) -> tuple[dict[str, Any], Any]:
    """(settings, table) of a sweep table; ConfigurationError if it is not one."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises its own kinds for a file that is not Parquet
        raise ConfigurationError(f"{path} is not a readable Parquet table "
                                 f"({type(exc).__name__})") from None
    raw = (table.schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise ConfigurationError(f"{path} is not a sweep table (no {META_KEY.decode()} "
                                 "metadata)")
    return json.loads(raw), table


def resume_records(path: Path, meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The records already in the table at ``path`` (none if there is no file), after checking
    that it was written with the settings ``meta`` and that its rows are the sweep's cases."""
    path = Path(path)
    if not path.exists():
        return []
    old, table = read_table(path)
    if old != meta:
        diff = sorted(k for k in set(old) | set(meta) if old.get(k) != meta.get(k))
        if "config" in diff:
            cfg_old, cfg_new = old.get("config") or {}, meta["config"]
            diff.remove("config")
            diff += [f"config.{k}" for k in sorted(set(cfg_old) | set(cfg_new))
                     if cfg_old.get(k) != cfg_new.get(k)]
        parts = ", ".join(f"{k} {_get(old, k)!r} (now {_get(meta, k)!r})" for k in diff)
        raise ConfigurationError(f"--resume: {path} was written with other settings: {parts}")
    missing = [c for c in to_table([], meta).schema.names if c not in table.column_names]
    if missing:
        raise ConfigurationError(f"--resume: {path} lacks the column{'s' * (len(missing) > 1)} "
                                 f"{', '.join(missing)}; it cannot be resumed (remove it, or "
                                 "write to another --parquet)")
    for col in ("index", "seed", "status", "settled", "delta_kind"):
        nulls = table.column(col).null_count
        if nulls:
            raise ConfigurationError(f"--resume: {path} has {nulls} row"
                                     f"{'s' * (nulls > 1)} without a {col}; it cannot be "
                                     "resumed (remove it, or write to another --parquet)")
    recs = from_table(table)
    seeds = sweep.case_seeds(meta["seed"], meta["n"])
    seen: set[int] = set()
    for r in recs:
        i = r["index"]
        if not 0 <= i < meta["n"] or i in seen or seeds[i] != r["seed"]:
            raise ConfigurationError(f"--resume: {path} has a row (index {i}, seed "
                                     f"{r['seed']}) that is not a case of this sweep")
        seen.add(i)
    return recs


def _get(d: dict[str, Any], key: str) -> Any:
    if key.startswith("config."):
        return (d.get("config") or {}).get(key[7:])
    return d.get(key)
