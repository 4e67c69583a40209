"""Scenes as text for people: commented TOML, the options in effect, the field reference.

``scene_to_toml(scene)`` writes every field (``load_scene`` of it gives an equal scene),
``format_options(scene)`` lists every option in effect (``mfemcontact check``) and
``schema_markdown()`` is the field reference of ``scenes/README.md`` (``mfemcontact schema``).
"""

from __future__ import annotations

import re

from .scene import _SECTION_KEYS, SECTIONS, Scene, _plain
from .toml_text import _toml_value, dict_to_toml


def scene_to_toml(scene: Scene, comments: bool = False) -> str:
    """TOML text of every field of the scene; ``tomllib`` reads it back to an equal scene.

    ``comments=True`` adds the unit and the documentation of each key and marks
    the keys ignored with these options.
    """
    if not comments:
        return dict_to_toml(scene.to_dict())
    used = {o.key: o.used for o in scene.options()}
    lines = [f"# scene {scene.name!r} (mfemcontact; all quantities SI)"]
    for sec, body in scene.to_dict().items():
        for b in (body if isinstance(body, list) else [body]):
            lines += ["", f"[[{sec}]]" if isinstance(body, list) else f"[{sec}]"]
            lines += _commented_keys(sec, b, used)
    return "\n".join(lines) + "\n"


def _commented_keys(sec, body, used) -> list[str]:
    """``key = value  # allowed; doc`` lines of one table."""
    lines = []
    specs = {ks.name: ks for ks in _SECTION_KEYS[sec]}
    for k, v in body.items():
        ks = specs[k]
        note = f"{ks.allowed()}; {ks.doc}"
        if not used.get(ks.key, True):
            note = "(ignored here) " + note
        lines.append(f"{k} = {_toml_value(v)}  # {note}")
    return lines


def format_options(scene: Scene) -> str:
    """MFEM-style listing of every option in effect."""
    where = f" (from {scene.base_dir})" if scene.base_dir else ""
    lines = [f"Scene {scene.name!r}, kind {scene.kind!r}{where}", "Options used:"]
    width = max(len(o.key) for o in scene.options())
    for o in scene.options():
        tags = []
        if o.derived:
            tags.append("derived")
        elif not o.explicit:
            tags.append("default")
        if not o.used:
            tags.append("unused")
        tag = f"   ({', '.join(tags)})" if tags else ""
        lines.append(f"   {o.key:<{width}} = {_toml_value(_plain(o.value))}{tag}")
    lines.append(f"   needs_contact = {scene.needs_contact}, needs_friction = "
                 f"{scene.needs_friction}, needs_regularisation = {scene.needs_regularisation}")
    if scene.hertz_radius is not None:
        lines.append(f"   hertz_radius  = {scene.hertz_radius:.6g} m")
    return "\n".join(lines)


def schema_markdown() -> str:
    """Markdown reference of every section and key (the body of scenes/README.md)."""
    out = []
    for sec, cls in SECTIONS.items():
        doc = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        doc = re.sub(r"\s+", " ", doc).replace("``", "`")
        out += [f"### [{sec}]", "", doc, "",
                "| key | unit | default | allowed | meaning |",
                "|---|---|---|---|---|"]
        for ks in _SECTION_KEYS[sec]:
            if ks.choices is not None:
                allowed = " \\| ".join(f"`{c}`" for c in ks.choices)
            else:
                allowed = ks.allowed().replace(f" [{ks.unit}]", "")
            dflt = ks.default_doc if ks.default_doc is not None else f"`{ks.default_text()}`"
            out.append(f"| `{ks.name}` | {ks.unit} | {dflt} | {allowed} | "
                       f"{ks.doc.replace('|', chr(92) + '|')} |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown())
