"""Recipes: defaults, one-line errors naming the key, the shipped recipes load."""

from __future__ import annotations

from pathlib import Path

import pytest

from imitgp.errors import RecipeError
from imitgp.evolve.recipe import load_recipe, to_toml

RECIPES = Path(__file__).resolve().parents[2] / "recipes"


@pytest.mark.parametrize("name", ["corridor.toml", "corridor-paper.toml",
                                  *sorted(p.relative_to(RECIPES).as_posix() for p in (RECIPES / "paper").glob("*.toml"))])
def test_shipped_recipes_load_and_plan(name):
    from imitgp.evolve.run import _baselines, _datasets, _run_info, prepare

    recipe = load_recipe(RECIPES / name)
    assert recipe.total_generations > 0
    plan = prepare(recipe)
    assert plan.phases and all("train" in phase.specs for phase in plan.phases)
    # what evolve does before the first generation: describe the run, fit the baselines
    info = _run_info(plan, recipe, _datasets(plan))
    _baselines(plan, info)
    imitating = any(phase.evaluation == "imitation" for phase in plan.phases)
    assert (info["baselines"] is not None) == (imitating and recipe.baselines.enabled)
    if name.endswith("-paper.toml"):  # the paper's scale: 4 islands of 100, 100 generations
        assert (recipe.evolution.islands, recipe.evolution.population, recipe.total_generations) == (4, 100, 100)


def test_the_paper_experiments_have_their_phases():
    kinds = lambda name: [p.evaluation for p in load_recipe(RECIPES / "paper" / name).phases]
    assert kinds("5.1-free-goal.toml") == ["goal"]
    assert kinds("5.2-two-phase.toml") == ["imitation", "goal"]
    incremental = load_recipe(RECIPES / "paper" / "5.2-incremental.toml")
    assert [p.table["world"] for p in incremental.phases] == ["bookshelves-1", "bookshelves-2", "bookshelves"]
    assert load_recipe(RECIPES / "paper" / "5.2-seeding.toml").structure.seeds
    restricted = load_recipe(RECIPES / "paper" / "5.3-restricted.toml")
    assert restricted.structure.kind == "restricted" and len(restricted.phases[-1].table["courses"]) == 4
    assert restricted.phases[-1].table["test_world"] == "bookshelves-test"
    seeded = load_recipe(RECIPES / "paper" / "5.3-restricted-seeded.toml")
    assert [p.seeds for p in seeded.phases] == [[], ["reference-flow-balance-restricted"]]
    assert not seeded.structure.seeds and not any(p.seeds for p in restricted.phases)
    symmetric = load_recipe(RECIPES / "paper" / "5.3-restricted-symmetric.toml")
    assert symmetric.structure.detection_grammar == "restricted-detection-symmetric"
    assert symmetric.objectives.select_on == "validation"
    assert symmetric.phases[-1].table["validation_world"] == "bookshelves-validation"
    assert load_recipe(RECIPES / "paper" / "6.2-corridor.toml").phases[0].table["test_world"] == "corridor"


def test_shrinkage_of_best_json_alone_is_planned_for_the_last_phase_only():
    from imitgp.evolve.run import _run_info, _datasets, prepare

    corridor = prepare(load_recipe(RECIPES / "corridor.toml"))  # shrinkage = "median"
    assert corridor.phases[0].specs["train"].fit.shrinkage == "none"  # evolution scores the full lines
    assert corridor.phases[0].specs["train_best"].fit.shrinkage == "median"
    # an imitation phase followed by a goal phase gives no best.json: nothing to shrink there
    recipe = load_recipe(RECIPES / "paper" / "5.2-two-phase.toml", {"learning": {"shrinkage": "median"}})
    plan = prepare(recipe)
    assert [p.evaluation for p in plan.phases] == ["imitation", "goal"]
    assert "train_best" not in plan.phases[0].specs
    assert _run_info(plan, recipe, _datasets(plan))["learning"]["shrinkage"] == "none"


def test_donkeycar_recipe_loads_once_its_dataset_is_recorded(tmp_path):
    text = (RECIPES / "donkeycar.toml").read_text().replace("../datasets/donkey-tub.mcap", str(tmp_path / "t.mcap"))
    (tmp_path / "t.mcap").write_bytes(b"x")
    (tmp_path / "donkeycar.toml").write_text(text)
    recipe = load_recipe(tmp_path / "donkeycar.toml")
    assert recipe.dataset.test_clips == ["39:"] and recipe.dataset.clip_seconds == 2.5
    assert recipe.limits_dict == {"forward": (0.0, 100.0), "yaw": (-90.0, 90.0)}
    assert recipe.learning.coefficients and recipe.learning.scaling and recipe.learning.folds == 8


def test_paper_recipe_is_the_papers_scale():
    recipe = load_recipe(RECIPES / "corridor-paper.toml")
    assert (recipe.evolution.islands, recipe.evolution.population, recipe.total_generations) == (4, 100, 100)
    assert (recipe.evolution.migration_interval, recipe.evolution.migrants) == (10, 5)
    assert recipe.evolution.crossover == 0.8 and recipe.evolution.mutation == 0.01
    assert recipe.evolution.parameter_mutation == 0.0
    # the paper fits nothing: formula (3) on the program as evolved
    assert not (recipe.learning.coefficients or recipe.learning.scaling)


def _recipe(tmp_path, text: str) -> Path:
    (tmp_path / "d.mcap").write_bytes(b"x")
    path = tmp_path / "r.toml"
    path.write_text('[dataset]\npath = "d.mcap"\n' + text)
    return path


@pytest.mark.parametrize("text,message", [
    ("[evolution]\nislandz = 4\n", r"recipe r.toml: \[evolution\] islandz is not a key; did you mean islands\?"),
    ("[evolution]\nislands = 'four'\n", r"\[evolution\] islands must be an integer, got 'four'"),
    ("[evolution]\nislands = 0\n", r"\[evolution\] islands must be at least 1"),
    ("[structure]\nkind = 'fancy'\n", r"\[structure\] kind must be one of command, free, restricted"),
    ("[evolutoin]\n", r"evolutoin is not a key; did you mean evolution\?"),
    ("[[phases]]\nevaluation = 'goals'\n", r"evaluation must be one of imitation, goal"),
    ("[[phases]]\nevaluation = 'goal'\nworld = 'bookshelvs'\n", r"\[goal\] world: .*'bookshelvs' is not a built-in world or a file; did you mean bookshelves\?"),
    ("[[phases]]\nevaluation = 'goal'\ncourses = ['z']\n", r"courses: world bookshelves has no course 'z'"),
    ("[[phases]]\nevaluation = 'goal'\ncourse = ['a']\n", r"course is not a key; did you mean courses\?"),
    ("[[phases]]\nevaluation = 'goal'\n[objectives]\nselect = 'Y'\n",
     r"select 'Y' is not an objective of the last phase \(G, C\)"),
    ("[structure]\nseeds = ['nope.json']\n", r"\[structure\] seeds: .*nope.json does not exist"),
    ("[[phases]]\nseeds = ['nope.json']\n", r"\[\[phases\]\] 1 seeds: .*nope.json does not exist"),
    ("[[phases]]\ngenerations = 2\n[[phases]]\ngenerations = 0\nseeds = ['reference-flow-balance']\n",
     r"\[\[phases\]\] 2 seeds: the phase has no generations"),
    ("[evolution]\nislands = 1\npopulation = 4\n[structure]\nseeds = ['reference-flow-balance']\n"
     "[[phases]]\nseeds = ['reference-flow-balance', 'reference-flow-balance', 'reference-flow-balance']\n",
     r"4 seeds for 1 island\(s\) of 4; at most 3 an island"),
    ("[evolution]\ncrossover = 1.5\n", r"are probabilities"),
    ("[limits]\nyaw = [90.0, -90.0]\n", r"\[limits\] yaw must be \[lo, hi\] with lo < hi"),
    ("[limits]\nforward = [1.0]\n", r"\[limits\] forward must be \[lo, hi\]"),
    ("[learning]\nfold = 3\n", r"\[learning\] fold is not a key; did you mean folds\?"),
    ("rotation = 'command'\n", r"rotation must be one of auto, odometry, visual, none"),
    ("validation = 0.2\nvalidation_clips = ['a']\n", r"not both"),
])
def test_recipe_mistakes_are_one_line_naming_the_key(tmp_path, text, message):
    with pytest.raises(RecipeError, match=message):
        load_recipe(_recipe(tmp_path, text))


def test_missing_dataset_is_named(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text('[dataset]\npath = "absent.mcap"\n')
    with pytest.raises(RecipeError, match=r"\[dataset\] path: .*absent.mcap does not exist"):
        load_recipe(path)


def test_defaults_and_resolved_toml_round_trip(tmp_path):
    import tomllib

    recipe = load_recipe(_recipe(tmp_path, "[evolution]\nseed = 7\n"))
    assert recipe.name == "r" and recipe.evolution.islands == 4 and recipe.evolution.seed == 7
    assert tomllib.loads(to_toml(recipe.data)) == recipe.data


def test_grammar_must_fit_the_structure(tmp_path):
    from imitgp.evolve.run import prepare

    dataset = RECIPES.parent / "datasets" / "corridor-sim.mcap"
    path = tmp_path / "r.toml"
    path.write_text(f'[dataset]\npath = "{dataset}"\n[structure]\nkind = "command"\n'
                    'grammar = "restricted-command"\n')
    with pytest.raises(RecipeError, match="uses previouslyFilteredImage, which only the command tree"):
        prepare(load_recipe(path))
    path.write_text(f'[dataset]\npath = "{dataset}"\n[structure]\nkind = "command"\n'
                    'grammar = "restricted-detection"\n')
    with pytest.raises(RecipeError, match="the command tree gives COMMAND, but grammar restricted-detection"):
        prepare(load_recipe(path))


def test_seed_of_another_structure_is_refused(tmp_path):
    from imitgp.evolve.run import prepare

    dataset = RECIPES.parent / "datasets" / "corridor-sim.mcap"
    path = tmp_path / "r.toml"
    path.write_text(f'[dataset]\npath = "{dataset}"\n[structure]\nkind = "free"\nseeds = ["reference-flow-balance"]\n')
    with pytest.raises(RecipeError, match="is a command program, the recipe evolves free"):
        prepare(load_recipe(path))


def test_early_stopping_needs_validation_clips(tmp_path):
    with pytest.raises(RecipeError, match="early_stopping needs a validation set in the last phase"):
        load_recipe(_recipe(tmp_path, "[objectives]\nearly_stopping = 3\n"))


def test_docs_list_every_recipe_key_with_its_default():
    from imitgp.evolve.recipe import schema_markdown

    docs = (RECIPES.parent / "docs" / "evolution.md").read_text()
    assert schema_markdown() in docs, "docs/evolution.md's key tables are stale: paste schema_markdown()"
