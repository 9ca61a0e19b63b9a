"""The study configuration's schema: the one place where study defaults are written.

``config.schema.yaml`` (package data next to this module, :data:`SCHEMA_PATH`)
gives every key of the study configuration (``config.yaml``) its type, range
and default. The workflow validates the configuration against it
(``workflow/rules/common.smk``, Snakemake's ``validate``, which fills in the
defaults); the package takes every default it needs from here
(:func:`defaults`, :func:`with_defaults`, :func:`setting`), so that a function
called with a partial configuration behaves as the workflow does.

Two sections list keys only: ``sweep`` (defaults: ``physics.sweep.SweepSettings``)
and ``scaling`` (defaults: ``physics.models.HysteresisScaling``); omitted keys
keep the defaults of those classes.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping
from importlib import resources
from typing import Any

#: path of the JSON schema (YAML) of the study configuration
SCHEMA_PATH = str(resources.files(__package__).joinpath("config.schema.yaml"))


@functools.cache
def _schema() -> dict:
    import yaml

    with open(SCHEMA_PATH) as fh:
        return yaml.safe_load(fh)


def schema() -> dict:
    """The schema as a dict (a copy)."""
    return copy.deepcopy(_schema())


def _resolve(sub: Mapping) -> Mapping:
    """``sub`` with local ``$ref`` (``#/$defs/NAME``) followed."""
    root = _schema()
    while "$ref" in sub:
        node: Any = root
        for part in sub["$ref"].removeprefix("#/").split("/"):
            node = node[part]
        sub = node
    return sub


def _fill(instance: dict, sub: Mapping) -> None:
    """Set the defaults of ``sub``'s properties in ``instance``, recursively, as
    Snakemake's ``validate`` does (a missing key gets its default; an object
    present, given or defaulted, gets its own properties' defaults)."""
    props = _resolve(sub).get("properties") or {}
    for name, s in props.items():
        if "default" in s and name not in instance:
            instance[name] = copy.deepcopy(s["default"])
    for name, s in props.items():
        if isinstance(instance.get(name), dict):
            _fill(instance[name], s)


def with_defaults(config: Mapping) -> dict:
    """A copy of ``config`` with every schema default filled in (no validation)."""
    out = copy.deepcopy(dict(config))
    _fill(out, _schema())
    return out


@functools.cache
def _defaults() -> dict:
    return with_defaults({})


def defaults() -> dict:
    """Every default of the schema, as the configuration ``{}`` gets them (a copy)."""
    return copy.deepcopy(_defaults())


def setting(config: Mapping, *keys: str) -> Any:
    """``config[k1][k2]...``, or the schema's default where ``config`` has no such key.

    Raises KeyError naming the dotted key if neither gives a value.
    """
    node: Any = config
    for k in keys:
        if isinstance(node, Mapping) and k in node:
            node = node[k]
        else:
            break
    else:
        return node
    node = _defaults()
    for k in keys:
        if not (isinstance(node, Mapping) and k in node):
            raise KeyError(f"config key {'.'.join(keys)}: not set and no default in the schema")
        node = node[k]
    return copy.deepcopy(node)
