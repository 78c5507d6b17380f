"""What is known about C. elegans cells: kind, side, neurotransmitter, class, body position.

The table ships with the package as ``data/cell_annotations.csv.gz`` (one row per known cell,
hermaphrodite and male), so annotating needs neither network nor the ``cect`` package.
``scripts/build_celegans_dataset.py`` regenerates it from the data ``cect`` bundles; its
sources and rules are in ``data/cell_annotations.json`` and ``docs/datasets.md``.

Columns of the table and where they go in :class:`~worminator.connectome.types.CellInfo`:

========================  ==================================================================
``kind``                  ``CellInfo.kind`` (sensory / interneuron / motor / muscle / other)
``side``                  ``CellInfo.side`` ("L", "R" or "")
``neurotransmitter``      ``CellInfo.neurotransmitter``: what the cell makes and releases
                          (Wang et al. 2024), several joined by "+", primary first
``x_um, y_um, z_um``      ``CellInfo.position_um`` where the source has it
``class``                 ``extra["class"]``: the cell class (``DD`` for DD1..DD6,
                          ``RME`` for RMED/RMEV/RMEL/RMER)
``tissue``                ``extra["tissue"]``: neuron / muscle / other (glia, epithelium...)
``nt_uptake``             ``extra["neurotransmitter_uptake"]``: taken up, not made
``nt_other``              ``extra["neurotransmitter_other"]``: orphan / unknown monoamine...
``nt_wormatlas``          ``extra["neurotransmitter_wormatlas"]``: the older WormAtlas /
                          OpenWorm assignment (what the Worminator paper's Table 1 used)
``description``           ``extra["description"]``: the WormAtlas name expansion
========================  ==================================================================
"""

from __future__ import annotations

import csv
import functools
import gzip
import io
import re
from collections.abc import Iterable, Mapping
from importlib import resources

from worminator.connectome.types import CellInfo, Connectome
from worminator.errors import ConnectomeError

ANNOTATIONS_FILE = "cell_annotations.csv.gz"

#: The columns of ``cell_annotations.csv.gz``, in file order.
COLUMNS = (
    "name", "kind", "side", "neurotransmitter", "x_um", "y_um", "z_um", "class", "tissue",
    "nt_uptake", "nt_other", "nt_wormatlas", "description",
)
# Table column -> key in CellInfo.extra (empty values are left out of extra).
_EXTRA_COLUMNS = {
    "class": "class",
    "tissue": "tissue",
    "nt_uptake": "neurotransmitter_uptake",
    "nt_other": "neurotransmitter_other",
    "nt_wormatlas": "neurotransmitter_wormatlas",
    "description": "description",
}

# Ventral-cord and male numbered classes: the trailing number indexes the cell along the
# body (DD1..DD6, VA1..VA12, CA01..CA09), it is not part of the class name. Pharyngeal
# I1L/I2L/I3 or M1/M2L are different classes, so a bare "strip the digits" rule is wrong.
_NUMBERED_CLASSES = ("AS", "DA", "DB", "DD", "VA", "VB", "VC", "VD", "CA", "CP", "DX", "EF")
_NUMBERED_RE = re.compile(rf"^({'|'.join(_NUMBERED_CLASSES)})0*(\d+)$")
_BODY_WALL_RE = re.compile(r"^M([DV])([LR])(\d+)$")
# Names a graph may use for body-wall muscles that the table spells differently.
_BWM_ALT_RE = re.compile(r"^BWM-([DV])([LR])0*(\d+)$")
# Busbice's rule for muscles in graphs we do not know: these never fire.
_MUSCLE_FALLBACK_RE = re.compile(r"^(M[DV][LR]\d+|MVU.*|MANAL|BWM(-[DV][LR]\d+)?)$")

# Names where the generic class rule (strip L/R, then merge a D/V pair) is wrong: RID and
# RIVL/RIVR, PVDL/PVDR and the male PVV, the male SPDL/SPDR and SPVL/SPVR look like the
# dorsal and ventral members of one class (as RMED/RMEV or OLQDL/OLQVL are) but are
# separate classes in WormAtlas.
_CLASS_EXCEPTIONS = {
    "RID": "RID", "RIVL": "RIV", "RIVR": "RIV",
    "PVDL": "PVD", "PVDR": "PVD", "PVV": "PVV",
    "SPDL": "SPD", "SPDR": "SPD", "SPVL": "SPV", "SPVR": "SPV",
}


def derive_class(name: str, population: Iterable[str]) -> str:
    """The cell class of ``name``, judged against the other cell names in ``population``.

    Rules, in order: body-wall muscles ``MDL05`` -> ``MDL``; numbered ventral-cord (and
    male) classes ``DD1``/``DD01`` -> ``DD``; a bilateral pair loses its L/R when the
    partner is in ``population`` (``ADFL`` -> ``ADF``, but the single cell ``AVL`` stays
    ``AVL``); a dorsal/ventral stem loses its D/V when the opposite stem exists too
    (``RMED``/``RMEV``/``RMEL`` -> ``RME``, ``IL1DL`` -> ``IL1``, ``SABD``/``SABVL`` ->
    ``SAB``). A few names the rules get wrong are listed in ``_CLASS_EXCEPTIONS``.
    """
    if name in _CLASS_EXCEPTIONS:
        return _CLASS_EXCEPTIONS[name]
    m = _BODY_WALL_RE.match(name)
    if m:
        return f"M{m.group(1)}{m.group(2)}"
    m = _NUMBERED_RE.match(name)
    if m:
        return m.group(1)
    # A frozenset goes through _stems_cached without being copied: callers that derive
    # many classes against one population (``classes``) pass one.
    names = population if isinstance(population, frozenset) else frozenset(population)
    stems = _stems_cached(names)
    stem = _stem(name, names)
    if len(stem) > 2 and stem[-1] in "DV":
        opposite = stem[:-1] + ("V" if stem[-1] == "D" else "D")
        if opposite in stems:
            return stem[:-1]
    return stem


def _stem(name: str, names: set | frozenset | dict) -> str:
    if len(name) > 2 and name[-1] in "LR":
        partner = name[:-1] + ("R" if name[-1] == "L" else "L")
        if partner in names:
            return name[:-1]
    return name


@functools.lru_cache(maxsize=16)
def _stems_cached(names: frozenset[str]) -> frozenset[str]:
    return frozenset(_stem(n, names) for n in names)


def derive_side(name: str, population: Iterable[str]) -> str:
    """"L"/"R" for a body-wall muscle or one of a bilateral pair present in ``population``."""
    m = _BODY_WALL_RE.match(name)
    if m:
        return m.group(2)
    names = population if isinstance(population, (set, frozenset, dict)) else set(population)
    if _stem(name, names) != name:
        return name[-1]
    return ""


def name_variants(name: str) -> list[str]:
    """Spellings of the same cell in other datasets: ``DD01``/``DD1``, ``BWM-DL05``/``MDL05``.

    The OpenWorm tables, cect and Busbice write ``DD1``, Cook et al. 2019 ``DD01``; male
    ``CA01`` keeps its zero in cect. Returned in the order they should be tried, ``name``
    first.
    """
    out = [name]
    m = _NUMBERED_RE.match(name)
    if m:
        out += [f"{m.group(1)}{int(m.group(2))}", f"{m.group(1)}{int(m.group(2)):02d}"]
    m = _BWM_ALT_RE.match(name)
    if m:
        out.append(f"M{m.group(1)}{m.group(2)}{int(m.group(3)):02d}")
    m = _BODY_WALL_RE.match(name)
    if m:
        out.append(f"M{m.group(1)}{m.group(2)}{int(m.group(3)):02d}")
    return list(dict.fromkeys(out))


@functools.cache
def _table_rows() -> dict[str, dict[str, str]]:
    """name -> raw row of the bundled table, read once per process."""
    try:
        raw = resources.files("worminator.connectome").joinpath("data", ANNOTATIONS_FILE).read_bytes()
    except FileNotFoundError:  # pragma: no cover - a broken install
        raise ConnectomeError(
            f"the bundled cell table data/{ANNOTATIONS_FILE} is missing; reinstall worminator"
        ) from None
    text = gzip.decompress(raw).decode("utf-8")
    reader = csv.DictReader(line for line in io.StringIO(text) if not line.startswith("#"))
    if tuple(reader.fieldnames or ()) != COLUMNS:
        raise ConnectomeError(
            f"data/{ANNOTATIONS_FILE} has columns {reader.fieldnames}; expected {list(COLUMNS)}"
        )
    return {row["name"]: row for row in reader}


def _info_from_row(row: Mapping[str, str]) -> CellInfo:
    pos = None
    if row["x_um"] != "":
        pos = (float(row["x_um"]), float(row["y_um"]), float(row["z_um"]))
    extra = {key: row[col] for col, key in _EXTRA_COLUMNS.items() if row[col]}
    return CellInfo(
        kind=row["kind"], side=row["side"], neurotransmitter=row["neurotransmitter"],
        position_um=pos, extra=extra,
    )


def known_cells() -> tuple[str, ...]:
    """Names of every cell in the bundled table (hermaphrodite and male)."""
    return tuple(_table_rows())


def lookup(name: str) -> CellInfo | None:
    """The bundled annotation of a C. elegans cell (any spelling in ``name_variants``)."""
    rows = _table_rows()
    for variant in name_variants(name):
        row = rows.get(variant)
        if row is not None:
            return _info_from_row(row)
    return None


def annotate(connectome: Connectome) -> Connectome:
    """``connectome`` with CellInfo filled in for every known C. elegans cell.

    Only cells whose info is still the default ``CellInfo()`` change, so metadata a reader
    took from the file wins and annotating twice is harmless. Unknown names stay
    ``"other"``, except names Busbice's program treats as muscles (MDL/MDR/MVL/MVR + number,
    MVU..., MANAL), which become ``"muscle"`` so that they never fire. Returns the same
    object when nothing changes.
    """
    default = CellInfo()
    names = connectome.cells
    population = set(names)
    updates: dict[str, CellInfo] = {}
    for name in names:
        if connectome.info[name] != default:
            continue
        info = lookup(name)
        if info is None:
            if _MUSCLE_FALLBACK_RE.match(name):
                info = CellInfo(kind="muscle", side=derive_side(name, population),
                                extra={"tissue": "muscle"})
            else:
                continue
        updates[name] = info
    if not updates:
        return connectome
    return connectome.with_info(updates)


def cell_class(connectome: Connectome, name: str) -> str:
    """The class of a cell: the annotation's ``extra["class"]`` or ``derive_class``."""
    cls = connectome.info[name].extra.get("class")
    if cls:
        return cls
    return derive_class(name, frozenset(connectome.cells))


def classes(connectome: Connectome) -> dict[str, tuple[str, ...]]:
    """class -> member cells (connectome order) for every class in ``connectome``."""
    out: dict[str, list[str]] = {}
    population = frozenset(connectome.cells)
    for name in connectome.cells:
        cls = connectome.info[name].extra.get("class") or derive_class(name, population)
        out.setdefault(cls, []).append(name)
    return {k: tuple(v) for k, v in out.items()}


__all__ = [
    "ANNOTATIONS_FILE", "COLUMNS", "annotate", "cell_class", "classes", "derive_class",
    "derive_side", "known_cells", "lookup", "name_variants",
]
