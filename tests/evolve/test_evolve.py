"""Evolution end to end: it learns a known function, writes its run, resumes exactly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from imitgp.data import Dataset
from imitgp.errors import RecipeError
from imitgp.evaluate.imitation import Imitation
from imitgp.evaluate.fitting import FitOptions
from imitgp.evolve.run import evolve
from imitgp.program.tree import Program
from tests.evolve.conftest import write_balance_dataset, write_recipe
from tests.conftest import interruptible


def constant_predictor_y(dataset, names) -> float:
    """Y of the best constant yaw (the clip set's mean) averaged over clips."""
    with Dataset.open(dataset) as ds:
        clips = [ds.clip(n) for n in names]
    mean = np.mean(np.concatenate([c.yaw_degps for c in clips]))
    return float(np.mean([np.sqrt(np.sum((c.yaw_degps - mean) ** 2)) for c in clips]))


def test_evolution_learns_a_brightness_balance(tmp_path, balance_dataset):
    # 2 islands x 50 x 20 generations (~1,500 evaluations); the paper's subtree mutation
    # plus parameter steps (without them this budget stays at the constant's level)
    recipe = write_recipe(tmp_path, balance_dataset, generations=20, population=50, param=0.2)
    run = evolve(recipe, out=tmp_path / "run")
    best = Program.load(run / "best.json")
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "finished" and len(info["validation_clips"]) == 2
    baseline = constant_predictor_y(balance_dataset, info["validation_clips"])
    with Dataset.open(balance_dataset) as ds:
        held_out = Imitation([ds.clip(n) for n in info["validation_clips"]])(best)
    assert held_out.valid
    # a constant is far from the balance; evolution finds the left/right window contrast
    assert held_out.objectives["Y"] < 0.3 * baseline, (held_out.objectives["Y"], baseline, best.pretty())
    # the training Y is out of fold: refitting best.json the same way gives it again
    with Dataset.open(balance_dataset) as ds:
        train = [ds.clip(n) for n in info["train_clips"]]
    options = FitOptions(coefficients=True, scaling=True, folds=info["learning"]["folds"])
    refit = Imitation(train, fit=options, limits=best.limits)(best, fit=True)
    assert best.objectives["Y"] == pytest.approx(refit.objectives["Y"], rel=1e-6)
    # in-sample it does at least as well as out of fold
    assert Imitation(train)(best).objectives["Y"] <= best.objectives["Y"] * (1 + 1e-9)


def test_run_directory_holds_what_the_design_says(tmp_path, balance_dataset):
    recipe = write_recipe(tmp_path, balance_dataset, generations=3, size=True)
    run = evolve(recipe, out=tmp_path / "run")
    assert {p.name for p in run.iterdir()} == {"recipe.toml", "run.json", "history.parquet", "checkpoint.json",
                                               "front.json", "best.json", "best-by-generation.jsonl"}
    per_generation = [json.loads(line) for line in (run / "best-by-generation.jsonl").read_text().splitlines()]
    assert [g["generation"] for g in per_generation] == [0, 1, 2, 3]
    ys = [g["objectives"]["Y"] for g in per_generation]
    assert ys == sorted(ys, reverse=True)  # elitist: the lowest Y never gets worse
    history = pq.read_table(run / "history.parquet").to_pydict()
    train = [i for i, s in enumerate(history["set"]) if s == "train"]
    assert set(history["generation"]) == {0, 1, 2, 3}
    # one row per evaluated individual: every hash evaluated once
    hashes = [history["hash"][i] for i in train]
    assert len(hashes) == len(set(hashes))
    assert len([i for i in train if history["generation"][i] == 0]) <= 2 * 16
    assert any(s == "validation" for s in history["set"])
    front = json.loads((run / "front.json").read_text())["programs"]
    assert front and all("size" in p["objectives"] for p in front)
    best = json.loads((run / "best.json").read_text())
    assert best["provenance"]["selected_on"] == "train"
    assert best["objectives"]["Y"] == min(p["objectives"]["Y"] for p in front)
    assert best["provenance"]["dataset"] == str(balance_dataset)
    checkpoint = json.loads((run / "checkpoint.json").read_text())
    assert checkpoint["generation"] == 3 and len(checkpoint["islands"]) == 2


def test_same_seed_same_front_whatever_the_executor(tmp_path, balance_dataset):
    serial = evolve(write_recipe(tmp_path, balance_dataset, generations=3, name="a.toml"), out=tmp_path / "a")
    pooled = evolve(write_recipe(tmp_path, balance_dataset, generations=3, executor="process", workers=2,
                                 name="b.toml"), out=tmp_path / "b")
    front = lambda run: [p["provenance"]["hash"] for p in json.loads((run / "front.json").read_text())["programs"]]
    assert front(serial) == front(pooled)


def _cli(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "imitgp", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=interruptible, **kwargs)


def _wait_for_generation(run, generation, process, timeout=60.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if json.loads((run / "checkpoint.json").read_text())["generation"] >= generation:
                return
        except (OSError, ValueError, KeyError):
            pass
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    raise AssertionError("the run did not reach the generation in time")


def test_resume_after_kill_9_ends_with_the_same_front(tmp_path, balance_dataset):
    recipe = write_recipe(tmp_path, balance_dataset, generations=10)
    whole = evolve(recipe, out=tmp_path / "whole")
    run = tmp_path / "killed"
    process = _cli("evolve", recipe, "--out", run)
    _wait_for_generation(run, 3, process)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert json.loads((run / "run.json").read_text())["status"] == "running"
    done = subprocess.run([sys.executable, "-m", "imitgp", "evolve", recipe, "--resume", run],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (run / "front.json").read_text().replace(str(run), "X") == \
        (whole / "front.json").read_text().replace(str(whole), "X")
    history = pq.read_table(run / "history.parquet").to_pydict()
    reference = pq.read_table(whole / "history.parquet").to_pydict()
    assert history["hash"] == reference["hash"] and history["generation"] == reference["generation"]
    assert (run / "best-by-generation.jsonl").read_text() == (whole / "best-by-generation.jsonl").read_text()


def test_ctrl_c_checkpoints_and_exits_cleanly(tmp_path, balance_dataset):
    recipe = write_recipe(tmp_path, balance_dataset, generations=200, executor="process", workers=2)
    run = tmp_path / "interrupted"
    process = _cli("evolve", recipe, "--out", run)
    _wait_for_generation(run, 2, process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    assert json.loads((run / "run.json").read_text())["status"] == "interrupted"
    assert json.loads((run / "checkpoint.json").read_text())["generation"] >= 2


def test_cli_evolve_and_eval_on_a_tiny_recipe(tmp_path, balance_dataset):
    recipe = write_recipe(tmp_path, balance_dataset, generations=2)
    done = subprocess.run([sys.executable, "-m", "imitgp", "evolve", recipe, "--out", tmp_path / "r", "--seed", "5"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "done:" in done.stderr and "best.json" in done.stderr
    assert "seed = 5" in (tmp_path / "r" / "recipe.toml").read_text()
    scored = subprocess.run([sys.executable, "-m", "imitgp", "eval", tmp_path / "r" / "best.json", "--json"],
                            capture_output=True, text=True, timeout=120)
    assert scored.returncode == 0, scored.stderr
    result = json.loads(scored.stdout)
    assert set(result["sets"]) == {"train", "validation"} and result["rotation"] == "visual"
    assert sum(len(s["clips"]) for s in result["sets"].values()) == 8
    assert np.isfinite(result["sets"]["validation"]["Y"])
    assert set(result["sets"]["validation"]["baselines"]) == {"constant", "ridge"}
    table = subprocess.run([sys.executable, "-m", "imitgp", "eval", tmp_path / "r" / "best.json", "--clips", "b0,b1",
                            "--per-clip"], capture_output=True, text=True, timeout=120)
    assert table.returncode == 0, table.stderr
    assert "b1" in table.stdout and "evolved" in table.stdout and "ridge" in table.stdout
    again = subprocess.run([sys.executable, "-m", "imitgp", "evolve", recipe, "--out", tmp_path / "r"],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "not empty" in again.stderr


def test_early_stopping_ends_the_run_when_validation_stalls(tmp_path, balance_dataset):
    recipe = write_recipe(tmp_path, balance_dataset, generations=60, param=0.0)
    recipe.write_text(recipe.read_text().replace("[objectives]", "[objectives]\nearly_stopping = 2"))
    run = evolve(recipe, out=tmp_path / "run")
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "finished" and info["generations"] < 60
    assert json.loads((run / "checkpoint.json").read_text())["stale"] >= 2
    # resuming a run that stopped early breeds nothing more
    before = (run / "front.json").read_text()
    evolve(recipe, resume=run)
    assert json.loads((run / "run.json").read_text())["generations"] == info["generations"]
    assert (run / "front.json").read_text() == before


def test_a_run_recorded_before_a_new_recipe_key_resumes(tmp_path, balance_dataset):
    from imitgp.errors import RunError

    recipe = write_recipe(tmp_path, balance_dataset, generations=1, param=0.0)
    run = evolve(recipe, out=tmp_path / "run")
    stored = run / "recipe.toml"
    assert 'shrinkage = "none"' in stored.read_text()
    # as an older imitgp wrote it, without the key: the run had the default's behaviour
    stored.write_text(stored.read_text().replace('shrinkage = "none"\n', ""))
    evolve(recipe, resume=run)
    # nor did a phase hold seeds then
    phases = stored.read_text().split("\n[[phases]]\n", 1)
    assert "seeds = []" in phases[1]
    stored.write_text(phases[0] + "\n[[phases]]\n" + phases[1].replace("seeds = []\n", ""))
    evolve(recipe, resume=run)
    # a key the run did record with another value is a different recipe
    stored.write_text(stored.read_text().replace("[learning]", '[learning]\nshrinkage = "median"'))
    with pytest.raises(RunError, match="another recipe"):
        evolve(recipe, resume=run)
    # a run that shrank before shrinkage_on existed shrank every program: "every", not the default
    every = {"learning": {"shrinkage": "median", "shrinkage_on": "every"}}
    older = evolve(recipe, out=tmp_path / "older", overrides=every)
    stored = older / "recipe.toml"
    assert 'shrinkage_on = "every"\n' in stored.read_text()
    stored.write_text(stored.read_text().replace('shrinkage_on = "every"\n', ""))
    with pytest.raises(RunError, match="another recipe"):
        evolve(recipe, resume=older, overrides={"learning": {"shrinkage": "median"}})
    evolve(recipe, resume=older, overrides=every)


@pytest.mark.parametrize("structure", ["restricted", "free", "restricted-symmetric"])
def test_other_structures_evolve(tmp_path, balance_dataset, structure):
    recipe = write_recipe(tmp_path, balance_dataset, generations=2)
    kind, _, variant = structure.partition("-")
    table = f'kind = "{kind}"' + ('\ndetection_grammar = "restricted-detection-symmetric"' if variant else "")
    recipe.write_text(recipe.read_text().replace('kind = "command"', table))
    run = evolve(recipe, out=tmp_path / "run")
    best = Program.load(run / "best.json")
    assert best.structure == kind
    if kind == "restricted":
        assert set(best.trees) == {"detection", "command"} and set(best.params) == {"goal_speed", "goal_gain"}
        detection = {node.op for path, node in best.nodes() if path.startswith("detection")}
        assert ("symmetricWindowsIntegral" in detection) == bool(variant)
        assert ("windowsIntegralCompute" in detection) != bool(variant)


def _run_record(run):
    history = pq.read_table(run / "history.parquet").to_pydict()
    front = [(p["provenance"]["hash"], p["objectives"]["F"], p["objectives"]["Y"])
             for p in json.loads((run / "front.json").read_text())["programs"]]
    return history["hash"], history["F"], history["Y"], history["generation"], front


def test_serial_process_and_ray_give_the_same_history_and_front(tmp_path, balance_dataset):
    pytest.importorskip("ray", reason="Ray is the optional cluster engine: pip install 'imitgp[ray]'")
    runs = {}
    for kind, workers in (("serial", 1), ("process", 2), ("ray", 2)):
        recipe = write_recipe(tmp_path, balance_dataset, generations=3, executor=kind, workers=workers,
                              name=f"{kind}.toml")
        runs[kind] = _run_record(evolve(recipe, out=tmp_path / kind))
    assert runs["serial"] == runs["process"] == runs["ray"]
    import ray

    assert not ray.is_initialized()  # the Ray it started is shut down: a later `ray stop` cannot end us


def test_ray_address_joins_a_cluster_started_with_ray_start(tmp_path, balance_dataset):
    pytest.importorskip("ray", reason="Ray is the optional cluster engine: pip install 'imitgp[ray]'")
    import shutil

    ray_cli = shutil.which("ray") or str(Path(sys.executable).with_name("ray"))
    if not Path(ray_cli).exists():
        pytest.skip("the ray command is not installed beside this Python")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    started = subprocess.run([ray_cli, "start", "--head", "--port=0", "--num-cpus=2", "--include-dashboard=false",
                              "--disable-usage-stats"], capture_output=True, text=True, timeout=120, env=env)
    assert started.returncode == 0, started.stderr
    try:
        address = next(line.split("'")[1] for line in started.stdout.splitlines() if "ray start --address=" in line)
        recipe = write_recipe(tmp_path, balance_dataset, generations=2, name="r.toml")
        done = subprocess.run([sys.executable, "-m", "imitgp", "evolve", recipe, "--out", tmp_path / "r",
                               "--ray-address", address], capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 0, done.stderr
        stored = (tmp_path / "r" / "recipe.toml").read_text()
        assert 'kind = "ray"' in stored and address in stored
        serial = evolve(write_recipe(tmp_path, balance_dataset, generations=2, name="s.toml"), out=tmp_path / "s")
        assert _run_record(tmp_path / "r") == _run_record(serial)
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=120, env=env)


GOAL_RECIPE = """
name = "goal"
[structure]
kind = "restricted"
max_depth = 5
max_size = 12
[goal]
world = "bookshelves"
courses = ["a", "d"]
t_max = 12
size = [64, 32]
{phases}
[evolution]
islands = 2
population = 6
migration_interval = 2
migrants = 1
seed = 4
[executor]
kind = "{executor}"
workers = {workers}
"""


def _goal_recipe(directory, name, phases, executor="serial", workers=1):
    path = directory / name
    path.write_text(GOAL_RECIPE.format(phases=phases, executor=executor, workers=workers))
    return path


def test_a_goal_phase_gives_the_same_front_serial_and_pooled(tmp_path):
    phases = '[[phases]]\nevaluation = "goal"\ngenerations = 2\n'
    serial = evolve(_goal_recipe(tmp_path, "s.toml", phases), out=tmp_path / "s")
    pooled = evolve(_goal_recipe(tmp_path, "p.toml", phases, "process", 2), out=tmp_path / "p")
    front = lambda run: [(p["provenance"]["hash"], p["objectives"]["G"], p["objectives"]["C"])
                         for p in json.loads((run / "front.json").read_text())["programs"]]
    assert front(serial) == front(pooled) and front(serial)
    info = json.loads((serial / "run.json").read_text())
    assert info["phases"][0]["objectives"] == ["G", "C"] and info["phases"][0]["train"]["courses"] == ["a", "d"]
    history = pq.read_table(serial / "history.parquet").to_pydict()
    assert {"G", "C", "reached"} <= set(history) and "F" not in history


def test_two_phase_evolution_imitates_then_reaches_the_goal(tmp_path):
    # 5.2: imitation of the expert's bookshelves demonstrations, then goal reaching
    demos = Path(__file__).resolve().parents[2] / "datasets" / "bookshelves-demos.mcap"
    phases = (f'[[phases]]\nevaluation = "imitation"\ngenerations = 2\npath = "{demos}"\nclips = ["000-*"]\n'
              'size = [64, 32]\n[[phases]]\nevaluation = "goal"\ngenerations = 2\n')
    run = evolve(_goal_recipe(tmp_path, "two.toml", phases), out=tmp_path / "two")
    info = json.loads((run / "run.json").read_text())
    assert [p["evaluation"] for p in info["phases"]] == ["imitation", "goal"]
    history = pq.read_table(run / "history.parquet").to_pydict()
    phase = np.asarray(history["phase"])
    generation = np.asarray(history["generation"])
    train = np.asarray(history["set"]) == "train"
    # the imitation phase scores F and Y; at generation 2 the whole population is re-evaluated by G and C
    assert np.isfinite(np.asarray(history["F"])[train & (phase == 0)]).any()
    assert np.isnan(np.asarray(history["G"])[train & (phase == 0)]).all()
    boundary = train & (phase == 1) & (generation == 2)
    assert boundary.sum() >= 6 and np.isfinite(np.asarray(history["G"])[boundary]).all()
    best = Program.load(run / "best.json")
    assert set(best.objectives) >= {"G", "C", "reached"} and best.provenance["evaluation"] == "goal"
    # better than the hand-designed flow-balance controller on the learning courses, on G or C
    from imitgp.sim.goal import GoalSpec

    reference = Program.load("reference-flow-balance")  # a shipped controller, by name
    spec = GoalSpec(world="bookshelves", courses=("a", "d"), t_max=12.0, size=(64, 32))
    mine, theirs = spec.build()(best), spec.build()(reference)
    assert mine.objectives["G"] < theirs.objectives["G"] or mine.objectives["C"] < theirs.objectives["C"]
    assert mine.objectives["G"] == pytest.approx(best.objectives["G"])


def test_a_phase_seed_joins_the_population_when_its_phase_starts(tmp_path):
    # a two-phase run seeded at its goal phase: the imitation phase cannot lose the seed
    demos = Path(__file__).resolve().parents[2] / "datasets" / "bookshelves-demos.mcap"
    phases = (f'[[phases]]\nevaluation = "imitation"\ngenerations = 1\npath = "{demos}"\nclips = ["000-*"]\n'
              'size = [64, 32]\n[[phases]]\nevaluation = "goal"\ngenerations = 1\n'
              'seeds = ["reference-flow-balance-restricted"]\n')
    path = _goal_recipe(tmp_path, "seeded.toml", phases)
    path.write_text(path.read_text().replace("max_depth = 5", "max_depth = 8"))
    run = evolve(path, out=tmp_path / "seeded")
    seed = Program.load("reference-flow-balance-restricted").hash
    history = pq.read_table(run / "history.parquet").to_pydict()
    rows = [k for k, h in enumerate(history["hash"]) if h == seed and history["set"][k] == "train"]
    assert rows and all(history["phase"][k] == 1 for k in rows)  # not in the first population
    assert min(history["generation"][k] for k in rows) == 1  # evaluated as the goal phase starts
    assert all(np.isfinite(history["G"][k]) for k in rows)
    stored = (run / "recipe.toml").read_text()
    assert "reference-flow-balance-restricted" in stored
    # run.json names the seeds by hash; a resume that would read other programs is refused
    info = json.loads((run / "run.json").read_text())
    assert info["phases"][1]["seeds"] == [seed] and "seeds" not in info["phases"][0]
    info["phases"][1]["seeds"] = ["0" * 24]
    (run / "run.json").write_text(json.dumps(info))
    from imitgp.errors import RunError

    with pytest.raises(RunError, match="the seeds of phase 2 changed"):
        evolve(path, resume=run)
    # a missing phase seed is a one-line recipe error naming the phase
    path.write_text(path.read_text().replace("reference-flow-balance-restricted", "nowhere.json"))
    with pytest.raises(RecipeError, match=r"\[\[phases\]\] 2 seeds: .*nowhere.json does not exist"):
        evolve(path, out=tmp_path / "missing")


def test_an_imitation_phase_with_a_test_world_drives_best_json_there(tmp_path):
    # 6.2: imitate the corridor expert, then drive best.json in the corridor world once
    corridor = Path(__file__).resolve().parents[2] / "datasets" / "corridor-sim.mcap"
    recipe = tmp_path / "c.toml"
    recipe.write_text(f'name = "c"\n[dataset]\npath = "{corridor}"\nclips = ["00[0-5]-*"]\nvalidation = 0.34\n'
                      'size = [40, 20]\ntest_world = "corridor"\ntest_courses = ["c01", "c06"]\n'
                      '[structure]\nkind = "command"\nmax_depth = 5\nmax_size = 12\n'
                      '[evolution]\nislands = 1\npopulation = 6\ngenerations = 1\nseed = 2\n'
                      '[executor]\nkind = "serial"\n')
    run = evolve(recipe, out=tmp_path / "run")
    info = json.loads((run / "run.json").read_text())
    assert info["baselines"]["validation"]["constant"]["Y"] > 0  # baselines beside a closed-loop test
    best = json.loads((run / "best.json").read_text())
    driven = best["objectives"]["test_world"]
    assert driven["world"] == "corridor" and [c["course"] for c in driven["courses"]] == ["c01", "c06"]
    assert {"G", "C", "reached"} <= set(driven)


def test_select_on_validation_chooses_best_json_by_its_validation_score(tmp_path, balance_dataset):
    recipe = write_recipe(tmp_path, balance_dataset, generations=3)
    run = evolve(recipe, out=tmp_path / "run", overrides={"objectives": {"select_on": "validation"}})
    front = json.loads((run / "front.json").read_text())["programs"]
    best = json.loads((run / "best.json").read_text())
    assert best["provenance"]["selected_on"] == "validation"
    assert best["objectives"]["validation"]["Y"] <= min(p["objectives"]["validation"]["Y"] for p in front)
    history = pq.read_table(run / "history.parquet").to_pydict()
    scored = [y for which, y in zip(history["set"], history["Y"]) if which == "validation"]
    assert best["objectives"]["validation"]["Y"] == min(scored)


def test_the_best_on_validation_is_kept_after_it_leaves_the_front(tmp_path):
    # the driver follows the brightness on two clips only: the front goes on to over-learn the
    # training clips, and its best member on the validation clips drops off it (Gagne, sec. 5.3)
    from imitgp.evolve.run import _restore

    dataset = write_balance_dataset(tmp_path / "few.mcap", following={1, 4}, seed=2)
    recipe = write_recipe(tmp_path, dataset, generations=8, population=8)
    run = evolve(recipe, out=tmp_path / "run", overrides={"objectives": {"select_on": "validation"}})
    best = json.loads((run / "best.json").read_text())
    front = json.loads((run / "front.json").read_text())["programs"]
    history = pq.read_table(run / "history.parquet").to_pydict()
    scored = [y for which, y in zip(history["set"], history["Y"]) if which == "validation"]
    on_front = min(p["objectives"]["validation"]["Y"] for p in front)
    assert best["objectives"]["validation"]["Y"] == min(scored) < on_front / 2
    assert best["provenance"]["selected_from"].startswith("the front of generation ")
    assert best["provenance"]["selected_from"].endswith("(phase 1)")
    assert best["provenance"]["hash"] not in {p["provenance"]["hash"] for p in front}
    _, _, champion = _restore(run / "checkpoint.json")  # a resume would choose it too
    assert champion.program.hash == best["provenance"]["hash"]


@pytest.mark.parametrize("target, coefficients", [("best", True), ("every", True), ("best", False)])
def test_shrinkage_on_best_fits_best_json_alone(tmp_path, target, coefficients):
    # the driver follows the brightness on two clips only: a line fitted to all does not carry over
    dataset = write_balance_dataset(tmp_path / "few.mcap", following={1, 4}, seed=2)
    recipe = write_recipe(tmp_path, dataset, generations=3)
    run = evolve(recipe, out=tmp_path / "run", overrides={"learning": {
        "shrinkage": "median", "shrinkage_on": target, "coefficients": coefficients}})
    info = json.loads((run / "run.json").read_text())
    assert info["learning"]["shrinkage"] == "median" and info["learning"]["shrinkage_on"] == target
    best = Program.load(run / "best.json")
    front = [Program.from_json(p) for p in json.loads((run / "front.json").read_text())["programs"]]
    with Dataset.open(dataset) as ds:
        train = [ds.clip(n) for n in info["train_clips"]]
        validation = [ds.clip(n) for n in info["validation_clips"]]
    shrunk = FitOptions(coefficients=coefficients, scaling=True, folds=8, shrinkage="median")
    full = FitOptions(coefficients=coefficients, scaling=True, folds=8)

    def refit(program, options):
        score = Imitation(train, fit=options, limits=program.limits)(program, fit=True)
        return Program.from_json(score.program) if score.program else program

    def lines(program):
        return [v for output in sorted(program.scaling) for v in program.scaling[output]]

    # the front as evolution scored it: full lines ("best") or shrunk ones ("every")
    member = front[0]
    assert lines(refit(member, shrunk if target == "every" else full)) == pytest.approx(lines(member))
    if target == "best":
        chosen = min(front, key=lambda p: (p.objectives["Y"], p.size, p.hash))  # select: Y (the default)
        assert lines(best) == pytest.approx(lines(refit(chosen, shrunk)))
        # some line is pulled toward the mean (the hash, which leaves out the scaling, may not change)
        assert any(abs(best.scaling[o][0]) < abs(chosen.scaling[o][0]) - 1e-9 for o in best.scaling)
        assert best.provenance["hash"] == best.hash
        assert Imitation(validation)(chosen).objectives["Y"] != pytest.approx(Imitation(validation)(best).objectives["Y"])
    # best.json's validation scores are its own
    held_out = Imitation(validation)(best).objectives
    assert best.objectives["validation"]["F"] == pytest.approx(held_out["F"])
    assert best.objectives["validation"]["Y"] == pytest.approx(held_out["Y"])
    assert info["best"]["validation"]["Y"] == pytest.approx(held_out["Y"])
    # the report says whose lines were shrunk
    from imitgp.view.report import write_report

    report = write_report(run, tmp_path / "report").markdown.read_text()
    whose = "best.json's lines" if target == "best" else "every program's lines"
    assert f"({whose} shrunk toward the mean, median rule)" in report
