"""The config-checking vocabulary shared by every YAML file of the tools.

Every error is a ConfigError whose message is one line naming the file, the
key and what was expected; the checks return the value converted (int,
float, a (lo, hi) pair, an absolute path).
"""
from __future__ import annotations

import math
import os
import re
from typing import Any

import yaml


class YamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads 5e4 and 1e-12 as floats (YAML 1.2 style).

    PyYAML follows YAML 1.1, where a float needs a dot ("5.0e4"); a config
    that writes "T_max: 5e4" would otherwise get a string.
    """


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


class ConfigError(ValueError):
    """A bad configuration: the message names the file and the key."""

    def __init__(self, source: str, key: str, expected: str, got: Any = None, *, show_got=True):
        detail = f", got {got!r}" if show_got else ""
        super().__init__(f"{source}: key '{key}': expected {expected}{detail}")
        self.source, self.key = source, key


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


BOOLEAN_HINT = ("; YAML reads unquoted on/off/yes/no/true/false as a boolean: quote a name "
                "that is one of these words, e.g. 'on'")


def check_mapping(src, key, value, allowed):
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(src, key, "a mapping" + (BOOLEAN_HINT if isinstance(value, bool) else ""),
                          value)
    for k in value:
        if k not in allowed:
            hint = BOOLEAN_HINT if isinstance(k, bool) else ""
            raise ConfigError(src, f"{key}.{k}" if key else str(k),
                              f"one of {sorted(map(str, allowed))} (unknown key){hint}", show_got=False)
    return value


def check_document(src, data, top_keys) -> dict:
    """A YAML document that is a mapping of known top-level settings."""
    if not isinstance(data, dict):
        raise ConfigError(src, "<top>", "a mapping of settings", type(data).__name__)
    return check_mapping(src, "", data, top_keys)


def check_run_name(src, data: dict, path: str) -> str:
    """The run's name (default: the config file's stem); it names folders, so no '/'."""
    name = data.get("name", os.path.splitext(os.path.basename(path))[0])
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(src, "name", "a non-empty string without '/'", name)
    return name


def check_number(src, key, value, *, positive=False, nonneg=False, integer=False):
    if integer:
        ok = isinstance(value, int) and not isinstance(value, bool)
        what = "an integer"
    else:
        ok = _is_number(value)
        what = "a number"
    if ok and positive and not value > 0:
        ok, what = False, f"a positive {what.split()[-1]}"
    elif ok and nonneg and value < 0:
        ok, what = False, f"a non-negative {what.split()[-1]}"
    elif positive:
        what = f"a positive {what.split()[-1]}"
    if not ok:
        raise ConfigError(src, key, what, value)
    return int(value) if integer else float(value)


def check_pair(src, key, value):
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(_is_number(v) for v in value)):
        raise ConfigError(src, key, "a [lower, upper] pair of numbers", value)
    if not value[0] <= value[1]:
        raise ConfigError(src, key, "lower <= upper", value)
    return (float(value[0]), float(value[1]))


def resolve_path(base_dir: str, path: str) -> str:
    """A path written in a config, relative to the config file's folder."""
    return os.path.normpath(os.path.join(base_dir, os.path.expanduser(path)))


def read_yaml(path: str):
    """(text, decoded document) of a YAML file; ConfigError with a one-line reason otherwise."""
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "an existing YAML file", show_got=False) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "<file>", "a readable UTF-8 YAML file",
                          type(exc).__name__, show_got=True) from None
    try:
        return text, yaml.load(text, Loader=YamlLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        parts = [f"line {mark.line + 1}, column {mark.column + 1}"] if mark is not None else []
        problem = " ".join(str(getattr(exc, "problem", "") or "").split())
        parts += [problem] if problem else []
        where = f" ({': '.join(parts)})" if parts else ""
        raise ConfigError(path, "<file>", f"valid YAML{where}", show_got=False) from None


def check_bool(src, key, value) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(src, key, "true or false", value)
    return value


def check_string(src, key, value, choices=None) -> str:
    if choices is not None and value not in choices:
        raise ConfigError(src, key, f"one of {list(choices)}", value)
    if not isinstance(value, str) or not value:
        raise ConfigError(src, key, "a non-empty string", value)
    return value


def check_path(src, key, value, base_dir: str, must_exist: bool = True, what: str = "a file") -> str:
    """A path written in a config, made absolute against the config's folder."""
    if not isinstance(value, str) or not value:
        raise ConfigError(src, key, f"a path to {what}", value)
    path = resolve_path(base_dir, value)
    if must_exist and not os.path.isfile(path):
        raise ConfigError(src, key, f"an existing {what.removeprefix('a ').removeprefix('an ')} "
                          "(relative paths are relative to the config's folder)", path)
    return path
