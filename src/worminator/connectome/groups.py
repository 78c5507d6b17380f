"""Named groups of cells: by kind, by neurotransmitter, the paper's Table 1, sensor presets.

``derive_groups(connectome)`` returns ``{name: cells}`` with the cells in connectome order,
for every group that has at least one member. Aliases (``serotonergic`` for ``serotonin``)
are keys too, mapping to the same tuple; ``list_groups`` gives each group once, with its
aliases and a description, for listings.

Groups come from the cells' metadata (``CellInfo``, filled in by
``annotations.annotate``), so a graph of unknown names still has ``neurons`` (every cell
that is not a muscle, Busbice's rule for which cells can fire) and ``muscle`` where
Busbice's muscle names occur. The neurotransmitter groups follow the annotation (Wang et
al. 2024 for C. elegans); the ``table1-*`` presets are the paper's fixed lists of classes
(what it ablated). ``docs/datasets.md`` compares the two.
"""

from __future__ import annotations

from dataclasses import dataclass

from worminator.connectome.types import Connectome


@dataclass(frozen=True)
class GroupInfo:
    """One group of ``list_groups``: cells in connectome order."""

    name: str
    description: str
    cells: tuple[str, ...]
    aliases: tuple[str, ...] = ()


# Neurotransmitter (as CellInfo names it, case-insensitive) -> (group, aliases).
NEUROTRANSMITTER_GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "acetylcholine": ("cholinergic", ("acetylcholine", "ach")),
    "glutamate": ("glutamatergic", ("glutamate",)),
    "gaba": ("gaba", ("gabaergic",)),
    "serotonin": ("serotonin", ("serotonergic", "5-ht")),
    "dopamine": ("dopamine", ("dopaminergic",)),
    "octopamine": ("octopamine", ("octopaminergic",)),
    "tyramine": ("tyramine", ("tyraminergic",)),
    "betaine": ("betaine", ("betainergic",)),
}
# Older tables spell some transmitters differently.
_NT_SPELLINGS = {"octapamine": "octopamine", "5-ht": "serotonin", "ach": "acetylcholine",
                 "glu": "glutamate", "da": "dopamine"}

#: The Worminator paper's Table 1: the neurons it ablated, by class.
TABLE1: dict[str, tuple[str, ...]] = {
    "table1-gaba": ("AVL", "DD", "DVB", "RIS", "RME", "VD"),
    "table1-serotonin": ("NSM", "RIH", "ADF", "AIM"),
    "table1-dopamine": ("ADE",),
}

#: Sensor presets: the neurons Busbice's robot (and the paper) fires for each stimulus.
SENSORY_PRESETS: dict[str, tuple[str, tuple[str, ...]]] = {
    "nose-touch": (
        "nose touch: the mechanosensory neurons Busbice's robot fires when its sonar sees "
        "an obstacle",
        ("FLPL", "FLPR", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVL", "OLQVR"),
    ),
    "food": (
        "food: the chemosensory neurons Busbice's robot fires when nothing is near",
        ("ADFL", "ADFR", "ASGL", "ASGR", "ASIL", "ASIR", "ASJL", "ASJR"),
    ),
}

_KIND_GROUPS = (
    ("sensory", "sensory neurons"),
    ("interneuron", "interneurons"),
    ("motor", "motor neurons"),
    ("muscle", "muscles (never fire in the busbice model)"),
)


def _nt_parts(text: str) -> list[str]:
    """"GABA+Acetylcholine" -> ["gaba", "acetylcholine"]; also the OpenWorm spellings
    "Serotonin, Acetylcholine" and "Serotonin_Acetylcholine"."""
    out = []
    for part in text.replace(",", "+").split("+"):
        key = _NT_SPELLINGS.get(part.strip().lower(), part.strip().lower())
        if not key:
            continue
        pieces = [_NT_SPELLINGS.get(p, p) for p in key.split("_")]
        if len(pieces) > 1 and all(p in NEUROTRANSMITTER_GROUPS for p in pieces):
            out.extend(pieces)
        else:
            out.append(key)
    return out


def _slug(text: str) -> str:
    return "-".join(text.lower().replace("_", " ").split())


def list_groups(connectome: Connectome) -> list[GroupInfo]:
    """Every non-empty group of ``connectome``, each once, in a stable order."""
    from worminator.connectome.annotations import classes

    cells = connectome.cells
    info = connectome.info
    out: list[GroupInfo] = []

    def add(name, description, members, aliases=()):
        members = tuple(members)
        if members:
            out.append(GroupInfo(name, description, members, tuple(aliases)))

    for kind, desc in _KIND_GROUPS:
        add(kind, desc, (c for c in cells if info[c].kind == kind))
    # Busbice: everything that is not a muscle can fire. Known non-neuronal cells (glia,
    # epithelia, hypodermis of the Cook datasets) are not neurons either.
    add("neurons", "every cell that is not a muscle (or another known non-neuronal cell)",
        (c for c in cells
         if info[c].kind != "muscle" and info[c].extra.get("tissue", "neuron") == "neuron"))

    by_nt: dict[str, list[str]] = {}
    for c in cells:
        for nt in _nt_parts(info[c].neurotransmitter):
            by_nt.setdefault(nt, []).append(c)
    known = [nt for nt in NEUROTRANSMITTER_GROUPS if nt in by_nt]
    others = sorted(nt for nt in by_nt if nt not in NEUROTRANSMITTER_GROUPS)
    for nt in known:
        group, aliases = NEUROTRANSMITTER_GROUPS[nt]
        add(group, f"cells that release {nt} (from the cell annotations)", by_nt[nt], aliases)
    for nt in others:
        add(_slug(nt), f"cells that release {nt} (from the cell annotations)", by_nt[nt])

    by_class = classes(connectome)
    for name, wanted in TABLE1.items():
        members = set()
        for cls in wanted:
            members.update(by_class.get(cls, ()))
            if cls in connectome.index:
                members.add(cls)
        add(name, f"the paper's Table 1 {name.split('-', 1)[1]} neurons: classes {', '.join(wanted)}",
            (c for c in cells if c in members))

    for name, (desc, names) in SENSORY_PRESETS.items():
        wanted = set(names)
        add(name, desc, (c for c in cells if c in wanted))

    add("left", "cells on the left side (L of a bilateral pair, left muscles)",
        (c for c in cells if info[c].side == "L"))
    add("right", "cells on the right side", (c for c in cells if info[c].side == "R"))
    return out


def derive_groups(connectome: Connectome) -> dict[str, tuple[str, ...]]:
    """name -> cells (connectome order) for every non-empty group, aliases included."""
    out: dict[str, tuple[str, ...]] = {}
    for g in list_groups(connectome):
        out.setdefault(g.name, g.cells)
        for alias in g.aliases:
            out.setdefault(alias, g.cells)
    return out


__all__ = [
    "GroupInfo", "NEUROTRANSMITTER_GROUPS", "SENSORY_PRESETS", "TABLE1", "derive_groups",
    "list_groups",
]
