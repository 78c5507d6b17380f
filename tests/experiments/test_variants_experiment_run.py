"""``worminator experiment run SPEC`` honours a spec's [variants] table (issue 12)."""

import json
import tomllib

import pytest

from worminator.cli import main
from worminator.experiments.spec import load_preset


def _small_variants_spec(tmp_path):
    """The paper-variants preset cut down: every run axis at its first option except the
    contact (stop, slide), the speed measure axis whole; Figure 3 with 2 draws per SD."""
    d = tomllib.loads(load_preset("paper-variants").to_toml())
    for axis in d["variants"]["axes"]:
        if axis["name"] not in ("contact", "speed"):
            axis["options"] = axis["options"][:1]
    d["populations"]["figure3"]["draws"] = 2
    d["populations"]["candidates"] = d["populations"]["candidates"][:1]
    d["name"] = "small-variants"
    import tomli_w

    path = tmp_path / "small_variants.toml"
    path.write_text(tomli_w.dumps(d))
    return path


def test_experiment_run_runs_every_variant_of_a_variants_spec(tmp_path, capsys):
    spec = _small_variants_spec(tmp_path)
    out = tmp_path / "out"
    rc = main(["experiment", "run", str(spec), "--out", str(out), "--robots", "2", "--duration", "20",
               "--workers", "1", "--no-progress"])
    assert rc == 0
    data = json.loads((out / "variants.json").read_text())
    # the four variants the spec lists (2 contacts x 2 speed measures), not its conditions run once
    assert [v["variant"] for v in data["variants"]] == [
        f"motor=programs,contact={c},rate=scan,network=celegans,speed={s}"
        for c in ("stop", "slide") for s in ("pose", "odometry")]
    assert all(v["figure3_population"]["draws"] == 2 for v in data["variants"])
    assert (out / "report.md").exists() and not (out / "runs").exists()
    assert "reproduces" in capsys.readouterr().out


@pytest.mark.parametrize("flags, named", [(["--resume"], "--resume"), (["--seeds", "3"], "--seeds"),
                                          (["--source", "celegans"], "--source"),
                                          (["--address", "auto"], "--address")])
def test_experiment_run_refuses_flags_a_variants_spec_cannot_take(tmp_path, capsys, flags, named):
    out = tmp_path / "out"
    rc = main(["experiment", "run", "paper-variants", "--out", str(out), *flags])
    assert rc == 2
    err = capsys.readouterr().err
    assert named in err and "[variants]" in err and "experiment paper-variants --spec paper-variants" in err
    assert "Traceback" not in err and not out.exists()
