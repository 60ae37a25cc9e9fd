"""Plant families: seeded, loadable, spread as documented, with an input bound active at the top set point."""

import numpy as np
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.bump_test import bump_test
from neuroctl.sim_bridge.families import FAMILIES, generate, write_plants
from neuroctl.sim_bridge.plant import Plant


def test_same_seed_same_files_and_every_plant_loads(tmp_path):
    a = write_plants(generate("mix", 8, 5), tmp_path / "a", "a", "cmd")
    b = write_plants(generate("mix", 8, 5), tmp_path / "b", "a", "cmd")
    files = sorted(p.name for p in a.parent.iterdir())
    assert len(files) == 9 and files == sorted(p.name for p in b.parent.iterdir())
    for name in files:
        assert (a.parent / name).read_text() == (b.parent / name).read_text()
    c = generate("mix", 8, 6)
    assert c[0].data != generate("mix", 8, 5)[0].data
    for name in files:
        if name != "suite.yaml":
            load_plant_spec(a.parent / name)


def test_families_spread_and_bounds_active_at_the_top_set_point():
    gains, deads = [], []
    for fam in ("fopdt", "sopdt"):
        for p in generate(fam, 8, 3):
            spec = load_plant_spec_from(p)
            plant = Plant(spec)
            k = float(plant.dc_gain()[0, 0])
            gains.append(k)
            deads.append(bump_test(spec).max_dead_time)
            u_top = plant.steady_input(p.setpoints[-1])[0, 0]
            bound = spec.u_max[0] if k > 0 else spec.u_min[0]
            assert 0.7 <= u_top / bound <= 0.95       # holding the top set point needs most of the range
    gains = np.abs(gains), np.sign(gains)
    assert gains[0].max() / gains[0].min() > 5 and set(gains[1]) == {-1.0, 1.0}
    assert min(deads) <= 1 and max(deads) >= 6
    conds = {fam: [np.linalg.cond(Plant(load_plant_spec_from(p)).dc_gain()) for p in generate(fam, 6, 3)]
             for fam in ("mimo_well", "mimo_ill")}
    assert max(conds["mimo_well"]) < 5 and min(conds["mimo_ill"]) > 15
    for p in generate("mimo_ill", 6, 3):
        plant = Plant(load_plant_spec_from(p))
        u = plant.steady_input(np.array(p.setpoints))
        assert np.all(np.abs(u) <= plant.u_max) and np.max(np.abs(u[-1]) / plant.u_max) >= 0.75
    assert set(FAMILIES) == {"fopdt", "sopdt", "mimo_well", "mimo_ill"}


def load_plant_spec_from(p):
    from neuroctl.runtime.plant_spec import parse_plant_spec

    return parse_plant_spec(p.data, p.name)
