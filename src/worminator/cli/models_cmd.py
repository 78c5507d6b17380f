"""``worminator models``: the registered neuron models with their parameters.

A contract model (:mod:`worminator.models.contract`) describes itself: state, parameters
with units and defaults, presets, input kind and source. A hand-written model (busbice,
lif) lists the defaults of its ``<Name>Params`` class, whose names carry their units, and
its constructor options (``NeuronModel.options``: busbice's ``order``, ``dtype``).
``--load FILE.py`` lists a model file's models too (a model written in one file, not
installed: ``run --model FILE.py`` runs it).
"""

from __future__ import annotations

import json

from worminator.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("models", help="list the neuron models with their parameters")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--load", action="append", default=[], metavar="FILE.py",
                   help="also load this model file (a model written in one file; docs/models.md "
                        "'Writing a neuron model'); repeatable")
    p.set_defaults(func=run)


def _unit(name: str) -> str:
    for suffix, unit in (("_s", "s"), ("_ms", "ms"), ("_mv", "mV"), ("_mohm", "MOhm"), ("_na", "nA")):
        if name.endswith(suffix):
            return unit
    return ""


def describe(model) -> dict:
    """One model as a JSON-able dict: name, doc, kind (contract / hand-written), params."""
    from worminator.models.base import param_defaults
    from worminator.models.contract import spec_of

    spec = spec_of(model)
    if spec is not None:
        return {"kind": "contract", **spec.describe()}
    params = []
    for name, value in param_defaults(model).items():
        value = list(value) if isinstance(value, tuple) else value
        params.append({"name": name, "unit": _unit(name), "default": value, "doc": ""})
    options = [{"name": name, "default": value if isinstance(value, (int, float, str, bool)) or value is None
                else str(value)} for name, value in model.options().items()]
    return {"kind": "hand-written", "name": model.name, "doc": model.describe(), "primary": model.primary,
            "params": params, "options": options, "time_step": model.time_step,
            "graded_input_scale": model.graded_input_scale}


def run(args) -> int:
    from worminator.models import available_models, get_model
    from worminator.models.base import load_model_file

    for path in args.load:
        try:
            load_model_file(path)
        except ConfigError as exc:
            raise ConfigError(f"--load: {exc}") from None
    models = [describe(get_model(n)) for n in available_models()]
    if args.json:
        print(json.dumps(models, indent=2))
        return 0
    for m in models:
        print(f"{m['name']} ({m['kind']}): {m['doc']}")
        if m.get("source"):
            print(f"  source: {m['source']}")
        if m.get("input"):
            print(f"  input: {m['input']}; state: " + ", ".join(f"{s['name']} [{s['unit']}]" for s in m["state"]))
        for p in m["params"]:
            unit = f" [{p['unit']}]" if p["unit"] else ""
            doc = f"  {p['doc']}" if p["doc"] else ""
            print(f"  {p['name']}{unit} = {p['default']}{doc}")
        if m.get("options"):
            print("  options: " + ", ".join(f"{o['name']} = {o['default']}" for o in m["options"]))
        if m.get("graded"):
            print("  from graded cells of other populations: graded_in_scale = its graded_scale")
        elif m.get("graded_input_scale") is not None:
            print(f"  from graded cells of other populations: graded_in_scale = {m['graded_input_scale']:g} "
                  "(current per unit weight at full activation, into i_ext)")
        else:
            print("  from graded cells of other populations: nothing (no graded input)")
        if m.get("presets"):
            default = f" (default {m['default_preset']})" if m.get("default_preset") else ""
            print(f"  presets{default}: " + "; ".join(
                f"{k} " + " ".join(f"{q}={v:g}" for q, v in vals.items()) for k, vals in m["presets"].items()))
        print()
    print("Choose one with --model NAME or --model FILE.py (run, simulate); parameters and options with "
          "model_params / compile_network(params={NAME: {...}}). See docs/models.md.")
    return 0
