"""Workbench preferences, stored in FreeCAD's parameter tree.

Group ``User parameter:BaseApp/Preferences/Mod/BladeCAM``; outside FreeCAD (tests) a plain
dictionary stands in. Keys and defaults are in :data:`DEFAULTS`.
"""

from __future__ import annotations

__all__ = ["CHOICES", "DEFAULTS", "GROUP", "Preferences", "load", "save"]

GROUP = "User parameter:BaseApp/Preferences/Mod/BladeCAM"

#: Preference keys, defaults and help texts.
DEFAULTS: dict[str, tuple[object, str]] = {
    "EngineMode": ("auto", "auto | subprocess | inprocess: how blade_cam runs"),
    "EnginePath": (
        "",
        "venv folder, its python or a blade-cam executable; empty: the project's .venv "
        "next to the addon, then blade-cam on PATH",
    ),
    "OutputFolder": ("", "where engine results go; empty: a folder next to the document"),
    "ToolDiameter": (6.0, "ball-end mill diameter (mm)"),
    "Scallop": (0.01, "scallop height of the finishing passes (mm)"),
    "Machine": ("", "machine for blade-cam --machine; empty: the engine's default"),
    "Dialect": ("linuxcnc", "G-code dialect: linuxcnc | fanuc"),
    "Post": ("linuxcnc", "FreeCAD post-processor for Export G-code: linuxcnc | fanuc | grbl"),
    "TimeoutSeconds": (1800.0, "longest engine run before it is stopped (s)"),
}


#: Preferences the page shows as combo boxes: the choices, in the order of the combo box
#: (FreeCAD's PrefComboBox stores the index). "" is "the engine's default".
CHOICES: dict[str, list[str]] = {
    "EngineMode": ["auto", "subprocess", "inprocess"],
    "Machine": ["", "generic-5axis-ac-trt", "generic-4axis-a", "generic-3axis"],
    "Dialect": ["linuxcnc", "fanuc"],
    "Post": ["linuxcnc", "fanuc", "grbl"],
}


class Preferences(dict):
    """The preference values, a ``dict`` keyed like :data:`DEFAULTS`."""


def _group():
    try:
        import FreeCAD
    except ImportError:
        return None
    return FreeCAD.ParamGet(GROUP)


def load() -> Preferences:
    """Read every preference (defaults for unset keys)."""
    values = Preferences({key: default for key, (default, _) in DEFAULTS.items()})
    group = _group()
    if group is None:
        return values
    for key, (default, _) in DEFAULTS.items():
        if isinstance(default, float):
            values[key] = group.GetFloat(key, default)
        elif key in CHOICES and group.GetInt(key, -1) >= 0:  # set on the preference page
            index = group.GetInt(key, -1)
            options = CHOICES[key]
            values[key] = options[index] if index < len(options) else default
        else:
            # An empty entry (e.g. a cleared field on the preference page) means the default.
            values[key] = group.GetString(key, str(default)) or str(default)
    return values


def save(values: dict) -> None:
    """Write preferences (unknown keys raise ``KeyError`` naming the key)."""
    group = _group()
    for key, value in values.items():
        if key not in DEFAULTS:
            raise KeyError(f"BladeCAM preference {key!r}: expected one of {sorted(DEFAULTS)}")
        if group is None:
            continue
        if isinstance(DEFAULTS[key][0], float):
            group.SetFloat(key, float(value))
        elif key in CHOICES and str(value) in CHOICES[key]:
            group.SetInt(key, CHOICES[key].index(str(value)))  # what the combo box shows
            group.RemString(key)
        else:  # free text (or a machine JSON file, not one of the choices)
            if key in CHOICES:
                group.RemInt(key)
            group.SetString(key, str(value))
