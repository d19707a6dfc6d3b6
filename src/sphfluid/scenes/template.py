"""A scene as a complete, commented TOML template (``sphfluid scenes --show NAME``).

Every key the scene uses is written with a comment from the scene schema
(:data:`scene.TOP_KEY_DOCS`, :data:`scene.SHAPE_KEYS`, ...) or, for [parameters], from the
parameter's declaration (meaning, unit, the solver's default); optional keys the scene
leaves out are listed as commented-out lines. Loading the template gives the same scene.
"""

from __future__ import annotations

import tomli_w

from .. import params as P
from . import scene as S

#: the column at which comments start (values longer than this push them right)
COMMENT_COLUMN = 34


def _value(v) -> str:
    """A TOML value on one line (tomli_w writes arrays over several)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "inf" if v == float("inf") else "-inf" if v == float("-inf") else "nan" if v != v else repr(v)
    if isinstance(v, str):
        return tomli_w.dumps({"v": v}).strip()[4:]
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{tomli_w.dumps({k: 0}).split(' =')[0]} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def _with_comment(text: str, comment: str) -> str:
    return f"{text:<{COMMENT_COLUMN - 1}} # {comment}" if comment else text


def _line(key: str, value, comment: str = "") -> str:
    return _with_comment(f"{key} = {_value(value)}", comment)


def _commented(line: str) -> str:
    return "# " + line


def _shape_comment(section: str, dim: int) -> str:
    shapes = S.SHAPES[section][dim]
    return " | ".join(f"{name}: {', '.join(keys)}" for name, keys in shapes.items())


def _key_comment(name: str) -> str:
    k = S.SHAPE_KEYS[name]
    unit = f"{k.unit}, " if k.unit not in ("", "1") else ""
    return f"{unit}{k.doc}"


def _param_comment(name: str, solver: str, dim: int) -> str:
    decl = P.declaration(name)
    default = P.Params(dim, {}, solver)[name]
    if isinstance(default, tuple):
        default = list(default)
    unit = f" [{decl.unit}]" if decl.unit and decl.unit != "1" else ""
    doc = " ".join(decl.doc.split()).rstrip(".")
    return f"{doc}{unit}; {solver} default {_value(default)}"


def scene_template(scene: S.Scene, title: str = "") -> str:
    """``scene`` as commented TOML; ``S.loads`` of the result gives the same scene."""
    d = scene.to_dict()
    dim = scene.dim
    out = [f"# {title or scene.name}: {scene.description}".rstrip(": "),
           "# Every key with its meaning; SI units. Save it, edit it, run it:",
           f"#   sphfluid scenes --show {scene.name} --dim {dim} > my-scene.toml",
           "#   sphfluid run my-scene.toml",
           "# Every shape and key: the manual's scene pages (docs/guide/scenes.md, docs/reference/scene-keys.md).",
           ""]
    for key in ("name", "description", "dimension", "solver", "end_time"):
        out.append(_line(key, d.pop(key), S.TOP_KEY_DOCS[key]))

    domain = d.pop("domain")
    out += ["", _with_comment("[domain]", S.TOP_KEY_DOCS["domain"])]
    for key in S.DOMAIN_KEYS:
        out.append(_line(key, domain[key], _key_comment(key)))

    for section in ("fluid", "obstacle"):
        blocks = d.pop(section, [])
        if not blocks and section == "obstacle":
            out += ["", _with_comment("# [[obstacle]]", f"{S.TOP_KEY_DOCS['obstacle']}; "
                                                        f"{_shape_comment('obstacle', dim)}")]
        for block in blocks:
            block = dict(block)
            out += ["", _with_comment(f"[[{section}]]", S.TOP_KEY_DOCS[section])]
            out.append(_line("shape", block.pop("shape"), _shape_comment(section, dim)))
            written = [k for k in block if k in S.SHAPE_KEYS]
            for key in written:
                out.append(_line(key, block.pop(key), _key_comment(key)))
            for key in S.OPTIONAL_KEYS[section]:  # optional keys the block leaves out: listed, commented
                if key not in written:
                    out.append(_commented(_line(key, [0.0] * dim, _key_comment(key))))
            for key, value in block.items():  # keys another part of the schema added
                out.append(_line(key, value))

    params = d.pop("parameters", {})
    out += ["", _with_comment("[parameters]", S.TOP_KEY_DOCS["parameters"])]
    for key, value in params.items():
        out.append(_line(key, value, _param_comment(key, scene.solver, dim)))
    defaults = P.Params(dim, {}, scene.solver)
    others = [p for p in P.all_parameters() if p.applies_to(scene.solver) and p.name not in params]
    if others:
        out.append(f"# the other parameters {scene.solver} reads, at their defaults:")
        for p in others:
            value = defaults[p.name]
            out.append(_commented(_line(p.name, list(value) if isinstance(value, tuple) else value,
                                        _param_comment(p.name, scene.solver, dim))))

    output = d.pop("output", {})
    out += ["", _with_comment("[output]", S.TOP_KEY_DOCS["output"])]
    for key, value in output.items():
        out.append(_line(key, value, S.OUTPUT_KEY_DOCS.get(key, "")))

    if d:  # sections this module does not know yet: written plainly, so the template still loads
        out += ["", tomli_w.dumps(d).rstrip()]
    return "\n".join(out) + "\n"
