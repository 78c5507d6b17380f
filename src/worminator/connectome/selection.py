"""Cell selections: turn ``"VD*, RME, @gaba, -VD13"`` into sorted cell indices.

A spec is a string or a sequence of strings; each string may hold several comma-separated
tokens. A token is, tried in this order:

1. an exact cell name (``AVAL``);
2. ``@group``: a group of ``groups.derive_groups`` (``@gaba``, ``@table1-gaba``); a glob
   after the ``@`` matches group names (``@table1-*``);
3. a glob over cell names (``VD*``, ``MDL[01]?``); it may match any spelling of a name,
   so ``DD0?`` finds DD1..DD6 where the data writes them unpadded;
4. a group name without the ``@`` (``gaba``, ``nose-touch``; case-insensitive);
5. a cell class, where no cell has that exact name (``DD`` -> DD1..DD6, ``RME`` -> RMED,
   RMEL, RMER, RMEV; ``AVL`` stays the single cell AVL);
6. another spelling of a cell name (``DD01`` for ``DD1`` and the other way round).

A token starting with ``-`` or ``!`` removes cells: the result is the union of the other
tokens minus the union of the removed ones (all cells if every token removes), whatever
the order. A token that matches nothing is a :class:`~worminator.errors.SelectionError`
naming it, with close names suggested.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable

import numpy as np

from worminator.connectome.types import Connectome, unknown_cell_message
from worminator.errors import SelectionError

_GLOB_CHARS = frozenset("*?[")


def _static_group_names() -> set[str]:
    """Every group name the package defines, present in a connectome or not."""
    from worminator.connectome import groups

    names = {"sensory", "interneuron", "motor", "muscle", "neurons", "left", "right"}
    for group, aliases in groups.NEUROTRANSMITTER_GROUPS.values():
        names.add(group)
        names.update(aliases)
    names.update(groups.TABLE1)
    names.update(groups.SENSORY_PRESETS)
    return names


def parse_spec(spec: str | Iterable[str]) -> list[tuple[bool, str]]:
    """(exclude, token) pairs of a spec; raises SelectionError for a spec of the wrong type."""
    if isinstance(spec, str):
        parts = [spec]
    else:
        try:
            parts = list(spec)
        except TypeError:
            raise SelectionError(
                f"a cell selection is a name, pattern or group, or a list of them, not {type(spec).__name__}"
            ) from None
    tokens: list[tuple[bool, str]] = []
    for part in parts:
        if isinstance(part, np.str_):
            part = str(part)
        if not isinstance(part, str):
            raise SelectionError(
                f"a cell selection holds names, patterns or groups, not {type(part).__name__} {part!r}"
            )
        for raw in part.split(","):
            token = raw.strip()
            if not token:
                continue
            exclude = token[0] in "-!"
            if exclude:
                token = token[1:].strip()
                if not token:
                    raise SelectionError(f"{raw.strip()!r} in a cell selection removes nothing")
            tokens.append((exclude, token))
    if not tokens:
        raise SelectionError("empty cell selection; name cells, patterns (VD*) or groups (@gaba)")
    return tokens


class _Resolver:
    """Resolves tokens against one connectome; groups and classes are computed on demand."""

    def __init__(self, connectome: Connectome) -> None:
        self.c = connectome
        self.where = connectome.source or connectome.name
        self._groups: dict[str, tuple[str, ...]] | None = None
        self._classes: dict[str, tuple[str, ...]] | None = None
        self._spellings: list[list[str]] | None = None

    @property
    def groups(self) -> dict[str, tuple[str, ...]]:
        if self._groups is None:
            from worminator.connectome.groups import derive_groups

            self._groups = derive_groups(self.c)
        return self._groups

    @property
    def classes(self) -> dict[str, tuple[str, ...]]:
        if self._classes is None:
            from worminator.connectome.annotations import classes

            self._classes = classes(self.c)
        return self._classes

    @property
    def spellings(self) -> list[list[str]]:
        """Per cell, its name and other spellings: a glob may match any (``DD0?``, DD1)."""
        if self._spellings is None:
            from worminator.connectome.annotations import name_variants

            self._spellings = [name_variants(c) for c in self.c.cells]
        return self._spellings

    def _variant(self, token: str) -> str | None:
        from worminator.connectome.annotations import name_variants

        for v in name_variants(token)[1:]:
            if v in self.c.index:
                return v
        return None

    def _group(self, name: str, explicit: bool) -> tuple[str, ...] | None:
        key = name.lower()
        members = self.groups.get(key)
        if members is not None:
            return members
        if key in _static_group_names():
            raise SelectionError(f"group {name!r} has no members in {self.where}")
        if explicit:
            known = sorted(self.groups)
            hint = unknown_cell_message(key, known).partition("; ")[2]
            raise SelectionError(
                f"unknown group '@{name}' in {self.where}" + (f"; {hint}" if hint else "")
                + f" (groups: {', '.join(known)})"
            )
        return None

    def resolve(self, token: str) -> list[int]:
        index = self.c.index
        if token in index:
            return [index[token]]
        if token.startswith("@"):
            name = token[1:].strip()
            if not name:
                raise SelectionError("'@' in a cell selection needs a group name (@gaba)")
            if _GLOB_CHARS & set(name):
                hits = [g for g in self.groups if fnmatch.fnmatchcase(g, name.lower())]
                if not hits:
                    raise SelectionError(f"pattern {token!r} matches no group in {self.where}")
                return [index[c] for g in hits for c in self.groups[g]]
            return [index[c] for c in self._group(name, explicit=True)]
        if _GLOB_CHARS & set(token):
            hits = [i for i, spellings in enumerate(self.spellings)
                    if any(fnmatch.fnmatchcase(s, token) for s in spellings)]
            if not hits:
                raise SelectionError(f"pattern {token!r} matches no cell in {self.where}")
            return hits
        members = self._group(token, explicit=False)
        if members is not None:
            return [index[c] for c in members]
        members = self.classes.get(token)
        if members is not None:
            return [index[c] for c in members]
        variant = self._variant(token)
        if variant is not None:
            return [index[variant]]
        known = list(self.c.cells) + sorted(self.groups) + sorted(self.classes)
        raise SelectionError(unknown_cell_message(token, dict.fromkeys(known), self.where))


def select(connectome: Connectome, spec: str | Iterable[str]) -> np.ndarray:
    """Indices (sorted, unique, int64) of the cells ``spec`` names; see the module doc."""
    resolver = _Resolver(connectome)
    include: set[int] = set()
    exclude: set[int] = set()
    any_include = False
    for is_exclude, token in parse_spec(spec):
        hits = resolver.resolve(token)
        if is_exclude:
            exclude.update(hits)
        else:
            any_include = True
            include.update(hits)
    if not any_include:
        include = set(range(connectome.n_cells))
    return np.array(sorted(include - exclude), dtype=np.int64)


def select_names(connectome: Connectome, spec: str | Iterable[str]) -> tuple[str, ...]:
    """The cell names of ``select`` (connectome order)."""
    return tuple(connectome.cells[i] for i in select(connectome, spec))


__all__ = ["parse_spec", "select", "select_names"]
