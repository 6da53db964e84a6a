"""The firmware side of runtime parameters: ``regiontrack_params.h`` of an export.

The header is generated from :attr:`regiontrack.system.System.parameter_layout`: a struct
``rt_params_t`` with one named field per marked number list (units and defaults in its
comments), ``RT_PARAMS_DEFAULT_INIT``, packing to and from the flat p the generated
controller takes, and ``rt_params_first_invalid`` - the checks of the config schema that a
single number or a pair can fail (finite; gains and sizes positive; waypoint times
increasing; depth band ``z_min < z_max``).  ``rt_controller_set_params`` (in
regiontrack_controller.c) calls it and keeps the previous parameters when it fails.
Everything is static inline in the header: no extra source file, no heap.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .csource import c_real

__all__ = ["ParamField", "param_fields", "params_header"]

#: element paths whose number the schema requires to be > 0
POSITIVE = (r"controller\.(Kv|Kp|Kd)(\[\d+\])?", r"controller\.alpha", r"adaptation\.gain(\[\d+\])?",
            r"regions.*\.(half_widths|kp|radius|semi_axes|potential_limit)(\[\d+\])?")


@dataclass
class ParamField:
    """One struct field: the numbers of ``group`` (a key path), dims, offset in p."""

    name: str
    group: str
    dims: tuple[int, ...]
    offset: int
    defaults: list[float]
    unit: str
    positive: bool

    @property
    def size(self) -> int:
        n = 1
        for d in self.dims:
            n *= d
        return n


def _group(path: str) -> tuple[str, tuple[int, ...]]:
    m = re.match(r"^(.*?)((?:\[\d+\])*)$", path)
    assert m is not None, "the pattern matches every string"
    return m.group(1), tuple(int(i) for i in re.findall(r"\d+", m.group(2)))


def param_fields(layout) -> list[ParamField]:
    """The fields of rt_params_t, in p order (numbers of one list, or one matrix, per field)."""
    from ..parametric import _c_name, _unit

    fields: list[ParamField] = []
    defaults = layout.defaults()
    for offset, path in enumerate(layout.element_paths):
        group, index = _group(path)
        if fields and fields[-1].group == group and fields[-1].offset + len(fields[-1].defaults) == offset:
            field = fields[-1]
            field.defaults.append(float(defaults[offset]))
            field.dims = tuple(max(d, i + 1) for d, i in zip(field.dims, index))
            continue
        fields.append(ParamField(_c_name(group), group, tuple(i + 1 for i in index), offset,
                                 [float(defaults[offset])], _unit(group),
                                 any(re.fullmatch(p, path) for p in POSITIVE)))
    for field in fields:
        if field.size != len(field.defaults):
            raise ValueError(f"{field.group}: not a rectangular array ({len(field.defaults)} numbers, "
                             f"dims {field.dims})")
    return fields


def _increasing_pairs(fields: list[ParamField]) -> list[tuple[int, int, str]]:
    """(i, j, why): p[j] must exceed p[i]."""
    pairs = []
    for f in fields:
        if f.group.endswith("waypoints.times"):
            pairs += [(f.offset + k, f.offset + k + 1, "waypoint times increase") for k in range(f.size - 1)]
    by_group = {f.group: f for f in fields}
    for group, f in by_group.items():
        if group.endswith(".z_min") and group[:-5] + "z_max" in by_group:
            pairs.append((f.offset, by_group[group[:-5] + "z_max"].offset, "z_min < z_max"))
    return pairs


def _initializer(field: ParamField, precision: str) -> str:
    values = [c_real(v, precision) for v in field.defaults]
    if not field.dims:
        return values[0]
    if len(field.dims) == 1:
        return "{" + ", ".join(values) + "}"
    cols = field.size // field.dims[0]
    rows = ["{" + ", ".join(values[r * cols:(r + 1) * cols]) + "}" for r in range(field.dims[0])]
    return "{" + ", ".join(rows) + "}"


def demo_change(fields: list[ParamField]) -> tuple[list[str], str]:
    """C statements (on ``rt_params_t *prm``) that change a region size and a waypoint, and a
    sentence saying what they do (the example's mid-run change)."""
    lines, what = [], []
    size = next((f for f in fields if re.search(r"regions.*\.(half_widths|radius|semi_axes)$", f.group)), None)
    if size is not None:
        first = "[0]" * len(size.dims)
        lines.append(f"prm->{size.name}{first} *= 1.5;")
        what.append(f"{size.group}{first} x 1.5")
    poses = next((f for f in fields if f.group.endswith("waypoints.poses")), None)
    if poses is not None and len(poses.dims) == 2:
        last = poses.dims[0] - 1
        lines.append(f"prm->{poses.name}[{last}][0] += 0.5;")
        what.append(f"{poses.group}[{last}][0] + 0.5 m")
    return lines, ", ".join(what) or "nothing (no region size or waypoint is a runtime parameter)"


def params_header(layout, precision: str, config_name: str, rt_version: str) -> str:
    """The text of ``regiontrack_params.h`` (included by regiontrack_controller.h)."""
    fields = param_fields(layout)
    n = layout.size
    out = [
        "/*",
        f" * regiontrack_params.h - runtime parameters of the controller of config {config_name}",
        f" * (its `parameters:`), generated by regiontrack {rt_version}.  Included by",
        " * regiontrack_controller.h; do not include it on its own.",
        " *",
        " * Change them at run time with rt_controller_set_params(&ctrl, &params): the values are",
        " * checked (finite; gains and sizes > 0; waypoint times increasing) and, if one fails,",
        " * RT_ERR_PARAMS is returned and the previous parameters stay in force.",
        " */",
        "#ifndef REGIONTRACK_PARAMS_H",
        "#define REGIONTRACK_PARAMS_H",
        "",
        "#include <math.h>",
        "",
        f"#define RT_N_P_FIELDS {len(fields)}",
        "",
        "/** The runtime parameters, one field per marked key path (units SI). */",
        "typedef struct rt_params {",
    ]
    for f in fields:
        dims = "".join(f"[{d}]" for d in f.dims)
        rule = "> 0" if f.positive else "finite"
        out.append(f"    rt_real {f.name}{dims};   /**< {f.group} [{f.unit or '-'}]: {rule}; "
                   f"default {_initializer(f, precision)}; p[{f.offset}..{f.offset + f.size - 1}] */")
    out += ["} rt_params_t;", "",
            "/** The config's values. */",
            "#define RT_PARAMS_DEFAULT_INIT { \\"]
    out += [f"    {_initializer(f, precision)}{',' if k < len(fields) - 1 else ''} \\" for k, f in enumerate(fields)]
    out += ["}", "", "/* Offset of each field in p (the generated controller's last input). */"]
    out += [f"#define RT_P_OFFSET_{f.name} {f.offset}" for f in fields]
    out += ["", "/** Copy the fields into the flat p (RT_N_P numbers, in layout order). */",
            "static inline void rt_params_pack(const rt_params_t *params, rt_real *p)", "{",
            "    int i;"]
    for f in fields:
        src = f"params->{f.name}" if not f.dims else f"((const rt_real *)params->{f.name})"
        if not f.dims:
            out.append(f"    p[{f.offset}] = {src};")
        else:
            out.append(f"    for (i = 0; i < {f.size}; ++i) p[{f.offset} + i] = {src}[i];")
    out += ["    (void)i;", "}", "", "/** The fields from a flat p. */",
            "static inline void rt_params_unpack(const rt_real *p, rt_params_t *params)", "{", "    int i;"]
    for f in fields:
        if not f.dims:
            out.append(f"    params->{f.name} = p[{f.offset}];")
        else:
            out.append(f"    for (i = 0; i < {f.size}; ++i) ((rt_real *)params->{f.name})[i] = p[{f.offset} + i];")
    positive = [0] * n
    for f in fields:
        if f.positive:
            positive[f.offset:f.offset + f.size] = [1] * f.size
    pairs = _increasing_pairs(fields)
    out += ["    (void)i;", "}", "",
            "/** 0 if every check holds, else 1 + the index in p of the first number that fails one. */",
            "static inline int rt_params_first_invalid(const rt_params_t *params)", "{",
            f"    static const unsigned char positive[{n}] = {{{', '.join(map(str, positive))}}};"]
    if pairs:
        out.append(f"    static const int increasing[{len(pairs)}][2] = "
                   f"{{{', '.join(f'{{{a}, {b}}}' for a, b, _ in pairs)}}};   /* "
                   + "; ".join(sorted({w for _, _, w in pairs})) + " */")
    out += [f"    rt_real p[{n}];", "    int i;", "    rt_params_pack(params, p);",
            f"    for (i = 0; i < {n}; ++i) {{",
            "        if (!isfinite(p[i]) || (positive[i] && !(p[i] > 0))) return i + 1;",
            "    }"]
    if pairs:
        out += [f"    for (i = 0; i < {len(pairs)}; ++i) {{",
                "        if (!(p[increasing[i][1]] > p[increasing[i][0]])) return increasing[i][1] + 1;",
                "    }"]
    lines, what = demo_change(fields)
    out += ["    return 0;", "}", "",
            f"/** What RT_PARAMS_DEMO_CHANGE does (examples/main.c, mid-run): {what}. */",
            f'#define RT_PARAMS_DEMO_DESCRIPTION "{what}"',
            "#define RT_PARAMS_DEMO_CHANGE(prm) do { " + " ".join(lines) + " } while (0)",
            "", "#endif /* REGIONTRACK_PARAMS_H */", ""]
    return "\n".join(out)
