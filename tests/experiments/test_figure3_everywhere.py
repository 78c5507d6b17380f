"""paper-variants --figure3-all: Figure 3's independent draws on every variant run (issue 12)."""

import dataclasses
import json

from worminator.cli import main
from worminator.experiments import populations as P
from worminator.experiments.spec import load_preset
from worminator.experiments.variants import plan

ONLY = {"rate": ["ros-50hz"], "network": ["celegans"], "contact": ["stop"], "motor": ["programs"]}


def test_by_default_the_50hz_variants_have_no_draws(tmp_path):
    spec = load_preset("paper-variants")  # [populations.figure3] only = { rate = "scan" }
    _, variants, pops = plan(spec, ONLY)
    assert not [j for j in P.population_jobs(spec, pops, variants, tmp_path) if j.key[0] == "figure3"]
    everywhere = dataclasses.replace(pops, figure3=dataclasses.replace(pops.figure3, only={}))
    draws = [j for j in P.population_jobs(spec, everywhere, variants, tmp_path) if j.key[0] == "figure3"]
    assert len(draws) == 1 + 4 * 20 and all(j.config["brain_dt_s"] == 0.02 for j in draws)


def test_figure3_all_gives_the_50hz_variants_their_draws(tmp_path, capsys):
    flags = [f"--only={a}={o[0]}" for a, o in ONLY.items()]
    rc = main(["experiment", "paper-variants", "--out", str(tmp_path / "all"), "--figure3-all", *flags,
               "--robots", "2", "--duration", "2", "--draws", "2", "--workers", "1", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    data = json.loads((tmp_path / "all" / "variants.json").read_text())
    assert [v["variant"] for v in data["variants"]] == [
        f"motor=programs,contact=stop,rate=ros-50hz,network=celegans,speed={s}" for s in ("pose", "odometry")]
    for v in data["variants"]:
        pop = v["figure3_population"]
        assert pop["draws"] == 2 and [p["draws"] for p in pop["points"]] == [2] * 5
