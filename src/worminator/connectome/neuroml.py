"""Read the network of a NeuroML 2 document as a Connectome (with libNeuroML).

What is read, from every ``<network>`` of the document (``<include>``d files are not
followed: they hold cell and synapse definitions, not the wiring):

- Cells come from ``<population>`` elements, in document order. A population lists its
  cells as ``<instance>`` elements or gives their number in ``size``. A population of one
  cell names that cell by the population id (c302 writes one population per neuron, named
  after it); a larger one names its cells ``pop[i]`` with ``i`` the instance id (or the
  index ``0..size-1``). Population properties ``type`` (or ``kind``/``cell_type``),
  ``side`` and ``neurotransmitter`` fill :class:`CellInfo` (without a kind property, the
  kind is guessed from the cell component's name, e.g. ``GenericMuscleCell`` is a muscle);
  other properties and the component go to ``CellInfo.extra``; an instance's
  ``<location>`` is its position in micrometres.
- Chemical edges: ``<projection>`` with ``<connection>`` (weight 1 each) and
  ``<connectionWD>`` (its ``weight``); ``<continuousProjection>`` (graded synapses) with
  ``<continuousConnection>``/``<continuousConnectionInstance>`` (1 each) and
  ``<continuousConnectionInstanceW>`` (its ``weight``); ``<synapticConnection>`` (1 each).
- Electrical edges: ``<electricalProjection>`` with ``<electricalConnection>``,
  ``<electricalConnectionInstance>`` (1 each) and ``<electricalConnectionInstanceW>`` (its
  ``weight``). A gap junction conducts both ways, so each one adds the edge in both
  directions (once for a cell coupled to itself); a file that lists A-B and B-A has two
  gap junctions, and both directions then carry the summed weight of the two.

Connections between the same pair of cells in the same class are summed. Weights are
taken as written: NeuroML puts the sign of a synapse (excitatory or inhibitory) in its
synapse component, which this reader does not interpret.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from collections.abc import Iterable, Iterator
from typing import Any

from worminator.connectome.readers import cell_info_from_attributes
from worminator.connectome.types import Connectome
from worminator.errors import ConnectomeError

#: Most cells one population may declare through ``size`` (guards against a corrupt size).
MAX_POPULATION_SIZE = 1_000_000

# ``pop[3]`` or ``../pop/3/component`` (the two ways NeuroML refers to a cell).
_CELL_REF = re.compile(r"^\s*(?:\.\./)?([^/\[\]\s]+)(?:\[(\d+)\]|/(\d+)(?:/[^/]*)?)\s*$")


def parse_neuroml(data: bytes, *, source: str = "<data>", name: str = "") -> Connectome:
    """Parse NeuroML 2 bytes into a Connectome (see the module docstring).

    ``source`` labels error messages and becomes ``Connectome.source``; the Connectome's
    name is the network id (or ``name`` where the network has none).
    """
    document = _load_document(data, source)
    return document_to_connectome(document, source=source, name=name)


def document_to_connectome(document: Any, *, source: str = "", name: str = "") -> Connectome:
    """A Connectome from a ``neuroml.NeuroMLDocument`` (see the module docstring)."""
    where = source or name or getattr(document, "id", None) or "NeuroML document"
    networks = list(document.networks or ())
    if not networks:
        raise ConnectomeError(f"{where}: the NeuroML document has no <network>")
    cells: list[str] = []
    info = {}
    # (population id, instance id) -> cell name
    lookup: dict[tuple[str, int], str] = {}
    for network in networks:
        for population in network.populations:
            for key, cell, cell_info in _population_cells(population, where):
                cells.append(cell)
                info[cell] = cell_info
                lookup[key] = cell
    edges: list[tuple[str, str, float, str]] = []
    for network in networks:
        edges.extend(_network_edges(network, lookup, where))
    network_name = networks[0].id if len(networks) == 1 else document.id
    return Connectome.from_edges(
        edges, cells=cells, info=info, name=str(network_name or name), source=source
    )


def _load_document(data: bytes, source: str):
    """Parse bytes with libNeuroML; any parser failure becomes a one-line ConnectomeError."""
    import neuroml
    from neuroml.nml.nml import parse as nml_parse

    # neuroml.loaders.NeuroMLLoader.load wraps this same call, but it takes a file name and
    # resets the process-wide warning filters; calling the parser on a buffer, with its
    # warnings scoped here, keeps parsing apart from file handling and the filters intact.
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            document = nml_parse(io.BytesIO(data), silence=True, print_warnings=False)
    except RecursionError:
        raise ConnectomeError(f"{source}: malformed NeuroML (nested too deeply)") from None
    except Exception as exc:
        # lxml raises XMLSyntaxError, the generated classes GDSParseError, ValueError,
        # TypeError, ... for bad content: all are input errors, reported as one line.
        raise ConnectomeError(f"{source}: malformed NeuroML ({_one_line(exc)})") from None
    if not isinstance(document, neuroml.NeuroMLDocument):
        raise ConnectomeError(f"{source}: not a NeuroML 2 document (root element is not <neuroml>)")
    return document


def _population_cells(population: Any, where: str) -> Iterator[tuple[tuple[str, int], str, Any]]:
    """((population id, instance id), cell name, CellInfo) for each cell of a population."""
    pop_id = population.id
    if not pop_id:
        raise ConnectomeError(f"{where}: a <population> has no id")
    properties = {
        str(p.tag): "" if p.value is None else str(p.value)
        for p in (population.properties or ())
        if p.tag is not None
    }
    if population.component:
        properties.setdefault("component", str(population.component))
        if not any(k in properties for k in ("type", "kind", "cell_type")):
            # c302 gives muscles no type property, only the component "GenericMuscleCell".
            properties["kind"] = str(population.component)
    instances = list(population.instances or ())
    if instances:
        ids = []
        for instance in instances:
            try:
                ids.append(int(instance.id))
            except (TypeError, ValueError):
                raise ConnectomeError(
                    f"{where}: population {pop_id}: instance id {instance.id!r} is not an integer"
                ) from None
        positions = [_position(instance) for instance in instances]
    else:
        size = population.size
        if size is None:
            raise ConnectomeError(f"{where}: population {pop_id} has neither instances nor a size")
        size = int(size)
        if not 0 <= size <= MAX_POPULATION_SIZE:
            raise ConnectomeError(
                f"{where}: population {pop_id} has size {size} (expected 0..{MAX_POPULATION_SIZE})"
            )
        ids = list(range(size))
        positions = [None] * size
    if len(set(ids)) != len(ids):
        raise ConnectomeError(f"{where}: population {pop_id} lists an instance id twice")
    single = len(ids) == 1
    for instance_id, position in zip(ids, positions, strict=True):
        attrs: dict[str, Any] = dict(properties)
        if position is not None:
            attrs.update(zip(("x_um", "y_um", "z_um"), position, strict=True))
        cell = pop_id if single else f"{pop_id}[{instance_id}]"
        yield (pop_id, instance_id), cell, cell_info_from_attributes(attrs)


def _position(instance: Any) -> tuple[float, float, float] | None:
    location = getattr(instance, "location", None)
    if location is None:
        return None
    try:
        xyz = (float(location.x), float(location.y), float(location.z))
    except (TypeError, ValueError):
        return None
    return xyz if all(math.isfinite(c) for c in xyz) else None


def _network_edges(
    network: Any, lookup: dict[tuple[str, int], str], where: str
) -> Iterator[tuple[str, str, float, str]]:
    """(pre name, post name, weight, class) for every connection of one network."""
    for projection in network.projections:
        conns = [(c, None) for c in projection.connections]
        conns += [(c, "weight") for c in projection.connection_wds]
        yield from _projection_edges(projection, conns, "chemical", lookup, where)
    for projection in network.continuous_projections:
        conns = [(c, None) for c in projection.continuous_connections]
        conns += [(c, None) for c in projection.continuous_connection_instances]
        conns += [(c, "weight") for c in projection.continuous_connection_instance_ws]
        yield from _projection_edges(projection, conns, "chemical", lookup, where)
    for projection in network.electrical_projections:
        conns = [(c, None) for c in projection.electrical_connections]
        conns += [(c, None) for c in projection.electrical_connection_instances]
        conns += [(c, "weight") for c in projection.electrical_connection_instance_ws]
        for pre, post, weight, cls in _projection_edges(projection, conns, "electrical", lookup, where):
            yield pre, post, weight, cls
            if pre != post:
                yield post, pre, weight, cls
    for conn in network.synaptic_connections:
        pre = _resolve_ref(conn.from_, None, lookup, f"{where}: synapticConnection")
        post = _resolve_ref(conn.to, None, lookup, f"{where}: synapticConnection")
        yield pre, post, 1.0, "chemical"


def _projection_edges(
    projection: Any,
    connections: Iterable[tuple[Any, str | None]],
    cls: str,
    lookup: dict[tuple[str, int], str],
    where: str,
) -> Iterator[tuple[str, str, float, str]]:
    """Edges of one projection; ``connections``: (connection, weight attribute or None)."""
    label = f"{where}: {_tag(projection)} {projection.id}"
    pre_pop = projection.presynaptic_population
    post_pop = projection.postsynaptic_population
    for conn, weight_attr in connections:
        pre_ref, post_ref = _cell_refs(conn)
        pre = _resolve_ref(pre_ref, pre_pop, lookup, label)
        post = _resolve_ref(post_ref, post_pop, lookup, label)
        weight = 1.0
        if weight_attr is not None:
            value = getattr(conn, weight_attr, None)
            weight = 1.0 if value is None else _finite_weight(value, f"{label}: edge {pre} -> {post}")
        yield pre, post, weight, cls


def _cell_refs(conn: Any) -> tuple[Any, Any]:
    """The pre and post cell references of a connection, whichever form it uses."""
    if hasattr(conn, "pre_cell_id"):  # <connection>, <connectionWD>: preCellId="../pop/0/c"
        return conn.pre_cell_id, conn.post_cell_id
    return conn.pre_cell, conn.post_cell  # the newer form: preCell="0" or "../pop/0/c"


def _resolve_ref(
    ref: Any, population: str | None, lookup: dict[tuple[str, int], str], label: str
) -> str:
    """The cell name for a reference (an index into ``population``, ``pop[i]`` or a path)."""
    text = "" if ref is None else str(ref).strip()
    pop, index = population, None
    if re.fullmatch(r"\d+", text):
        index = int(text)
    else:
        match = _CELL_REF.match(text)
        if match:
            pop = match.group(1)
            index = int(match.group(2) or match.group(3))
    if index is None or pop is None:
        raise ConnectomeError(f"{label}: cannot read cell reference {text!r}")
    if population is not None and pop != population:
        raise ConnectomeError(
            f"{label}: cell reference {text!r} is not in population {population}"
        )
    cell = lookup.get((pop, index))
    if cell is None:
        known = {p for p, _ in lookup}
        problem = f"no cell {index} in population {pop}" if pop in known else f"unknown population {pop}"
        raise ConnectomeError(f"{label}: {problem}")
    return cell


def _finite_weight(value: Any, what: str) -> float:
    try:
        weight = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConnectomeError(f"{what} has weight {value!r} (not a number)") from None
    if not math.isfinite(weight):
        raise ConnectomeError(f"{what} has weight {value!r} (not a finite number)")
    return weight


def _tag(projection: Any) -> str:
    """The NeuroML element name of a projection object, for messages."""
    name = type(projection).__name__
    return name[0].lower() + name[1:]


def _one_line(exc: BaseException, limit: int = 200) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


__all__ = ["MAX_POPULATION_SIZE", "document_to_connectome", "parse_neuroml"]
