"""A reader for GrADS data descriptor files (.ctl) and the plain binary gridded data
they describe, enough for GrADS's own example `model.ctl` / `model.dat` and for
ordinary binary descriptors like it.

Handled: DSET (with the leading ^ meaning "beside the descriptor"), TITLE, UNDEF,
OPTIONS (little_endian, big_endian, byteswapped, sequential, yrev, zrev;
template is refused), FILEHEADER, THEADER, XYHEADER, XDEF/YDEF/ZDEF (LINEAR and
LEVELS, the LEVELS values may run over several lines), TDEF (LINEAR), VARS ... ENDVARS
with the level count and 4-byte float units code (99, or 0, or -1,...
are not supported). DTYPE other than the default binary is refused.

Data layout (GrADS's documentation, "Structure of a Gridded Binary Data File"): an
optional file header of FILEHEADER bytes; then for each time step an optional
THEADER, then each variable in VARS order, each level of it (a variable with 0
levels has one), each level an x-y grid of XDEF*YDEF 4-byte floats, x varying
fastest, optionally preceded by XYHEADER bytes. With OPTIONS sequential each x-y
grid is a Fortran unformatted record: a 4-byte length before and after it.
"""

import os

import numpy as np


class CtlError(Exception):
    pass


def _tokens(path):
    """(keyword, rest-of-tokens, line number) for each non-comment line."""
    with open(path, "r", encoding="latin-1") as f:
        for n, raw in enumerate(f, 1):
            line = raw.strip()
            if not line or line.startswith("*") or line.startswith("@"):
                continue
            parts = line.split()
            yield parts[0].upper(), parts[1:], n, line


def _parse_dim(name, args, more):
    """XDEF/YDEF/ZDEF n LINEAR start step | n LEVELS v1 v2 ... (continued lines)."""
    if len(args) < 2:
        raise CtlError(f"{name}: need a size and a mapping")
    n = int(args[0])
    kind = args[1].upper()
    if kind == "LINEAR":
        if len(args) < 4:
            raise CtlError(f"{name} LINEAR: need start and increment")
        start, step = float(args[2]), float(args[3])
        return {"n": n, "kind": "linear", "start": start, "step": step,
                "values": [start + i * step for i in range(n)]}
    if kind == "LEVELS":
        vals = [float(v) for v in args[2:]]
        while len(vals) < n:
            try:
                _kw, rest, _ln, line = next(more)
            except StopIteration:
                raise CtlError(f"{name} LEVELS: file ended after {len(vals)} of {n} values")
            vals.extend(float(v) for v in line.split())
        if len(vals) != n:
            raise CtlError(f"{name} LEVELS: {len(vals)} values for size {n}")
        return {"n": n, "kind": "levels", "values": vals}
    raise CtlError(f"{name}: mapping {args[1]} not supported (LINEAR and LEVELS are)")


def parse_ctl(path):
    ctl = {
        "path": os.path.abspath(path), "dset": None, "title": "", "undef": None,
        "byteorder": "<" if np.little_endian else ">", "byteorder_named": "native",
        "sequential": False, "yrev": False, "zrev": False,
        "fileheader": 0, "theader": 0, "xyheader": 0, "vars": [],
    }
    it = _tokens(path)
    for kw, args, ln, line in it:
        if kw == "DSET":
            d = line.split(None, 1)[1].strip()
            if d.startswith("^"):
                d = os.path.join(os.path.dirname(ctl["path"]), d[1:])
            ctl["dset"] = d
        elif kw == "TITLE":
            ctl["title"] = line.split(None, 1)[1].strip() if len(args) else ""
        elif kw == "UNDEF":
            ctl["undef"] = float(args[0])
        elif kw == "DTYPE":
            raise CtlError(f"line {ln}: DTYPE {args[0]} not supported (plain binary only)")
        elif kw == "OPTIONS":
            for o in (a.lower() for a in args):
                if o == "little_endian":
                    ctl["byteorder"], ctl["byteorder_named"] = "<", "little_endian"
                elif o == "big_endian":
                    ctl["byteorder"], ctl["byteorder_named"] = ">", "big_endian"
                elif o == "byteswapped":
                    ctl["byteorder"] = ">" if np.little_endian else "<"
                    ctl["byteorder_named"] = "byteswapped"
                elif o == "sequential":
                    ctl["sequential"] = True
                elif o == "yrev":
                    ctl["yrev"] = True
                elif o == "zrev":
                    ctl["zrev"] = True
                elif o == "template":
                    raise CtlError(f"line {ln}: OPTIONS template not supported")
                elif o in ("cray_32bit_ieee",):
                    raise CtlError(f"line {ln}: OPTIONS {o} not supported")
                # 365_day_calendar, pascals and the like do not change the layout.
        elif kw == "FILEHEADER":
            ctl["fileheader"] = int(args[0])
        elif kw == "THEADER":
            ctl["theader"] = int(args[0])
        elif kw == "XYHEADER":
            ctl["xyheader"] = int(args[0])
        elif kw in ("XDEF", "YDEF", "ZDEF"):
            ctl[kw.lower()] = _parse_dim(kw, args, it)
        elif kw == "TDEF":
            n = int(args[0])
            if args[1].upper() != "LINEAR":
                raise CtlError(f"line {ln}: TDEF {args[1]} not supported")
            ctl["tdef"] = {"n": n, "start": args[2], "step": args[3]}
        elif kw == "VARS":
            nvars = int(args[0])
            for _ in range(nvars):
                try:
                    _vkw, _vargs, vln, vline = next(it)
                except StopIteration:
                    raise CtlError("VARS: file ended before ENDVARS")
                parts = vline.split()
                name = parts[0].split("=>")[-1]
                nlev = int(parts[1])
                units = parts[2]
                if units not in ("99", "0"):
                    raise CtlError(f"line {vln}: variable {name}: units {units} not supported (4-byte floats only)")
                ctl["vars"].append({"name": name, "levels": nlev, "units": units,
                                    "description": " ".join(parts[3:])})
            _ekw, _eargs, eln, _eline = next(it)
            if _ekw != "ENDVARS":
                raise CtlError(f"line {eln}: expected ENDVARS after {nvars} variables")
        elif kw == "ENDVARS":
            raise CtlError(f"line {ln}: ENDVARS without VARS")
        # PDEF, EDEF, CHSUB, VECTORPAIRS ... would matter for other files; none here.
    for need in ("dset", "undef", "xdef", "ydef", "zdef", "tdef"):
        if ctl.get(need) is None:
            raise CtlError(f"{path}: no {need.upper()} record")
    if not ctl["vars"]:
        raise CtlError(f"{path}: no VARS")
    return ctl


def _layout(ctl):
    """Byte offset of each (time, variable, level) x-y grid, and the file size."""
    nx, ny = ctl["xdef"]["n"], ctl["ydef"]["n"]
    grid_bytes = ctl["xyheader"] + nx * ny * 4 + (8 if ctl["sequential"] else 0)
    per_time = ctl["theader"] + sum(max(v["levels"], 1) * grid_bytes for v in ctl["vars"])
    return grid_bytes, per_time, ctl["fileheader"] + ctl["tdef"]["n"] * per_time


def expected_size(ctl):
    return _layout(ctl)[2]


def read_var(ctl, name, t=0):
    """The variable `name` at time index t as float32 array [x][y][z] (shape
    (nx, ny, nlev)), raw: UNDEF values are left as they are in the file. With yrev /
    zrev the data is flipped so that indices increase with the YDEF / ZDEF values."""
    nx, ny = ctl["xdef"]["n"], ctl["ydef"]["n"]
    grid_bytes, per_time, total = _layout(ctl)
    size = os.path.getsize(ctl["dset"])
    if size != total:
        raise CtlError(f"{ctl['dset']}: {size} bytes, the descriptor implies {total}")
    if not 0 <= t < ctl["tdef"]["n"]:
        raise CtlError(f"time index {t} outside 0..{ctl['tdef']['n'] - 1}")
    offset = ctl["fileheader"] + t * per_time + ctl["theader"]
    var = None
    for v in ctl["vars"]:
        if v["name"].lower() == name.lower():
            var = v
            break
        offset += max(v["levels"], 1) * grid_bytes
    if var is None:
        raise CtlError(f"no variable {name} (has {[v['name'] for v in ctl['vars']]})")
    nlev = max(var["levels"], 1)
    dtype = np.dtype(ctl["byteorder"] + "f4")
    out = np.empty((nlev, ny, nx), dtype=np.float32)
    with open(ctl["dset"], "rb") as f:
        for k in range(nlev):
            f.seek(offset + k * grid_bytes + ctl["xyheader"])
            if ctl["sequential"]:
                marker = np.frombuffer(f.read(4), dtype=ctl["byteorder"] + "i4")[0]
                if marker != nx * ny * 4:
                    raise CtlError(f"{name} level {k}: record length {marker}, expected {nx * ny * 4}")
            out[k] = np.frombuffer(f.read(nx * ny * 4), dtype=dtype).reshape(ny, nx)
    if ctl["yrev"]:
        out = out[:, ::-1, :]
    if ctl["zrev"]:
        out = out[::-1, :, :]
    return np.ascontiguousarray(out.transpose(2, 1, 0))


def undef_mask(ctl, a):
    """True where `a` holds the UNDEF value. GrADS compares with a small relative
    tolerance; the values in a file written with that UNDEF are exact, and both
    tests agree on model.dat (the converter checks)."""
    u = np.float32(ctl["undef"])
    return np.isclose(a, u, rtol=1e-5, atol=0.0)
