"""Training settings: validated once, the flags of strelc train and recipe files generated from them."""

from __future__ import annotations

import argparse
import inspect
from pathlib import Path

import pytest

from strelc.cli import train as cli_train
from strelc.learn import settings as st
from strelc.learn.settings import DaggerSettings, FitSettings, ModelSettings, SettingsError, TrainSettings, TuneSettings

RECIPE = Path(__file__).resolve().parents[1] / "examples" / "manet" / "hard-dagger.toml"
KEPT = ("--dagger 22 --dagger-window 3 --dagger-epochs 40 --dagger-lr 3e-4 --dagger-focus 4 --finetune 300 "
        "--finetune-batch 512 --finetune-lr 3e-4 --finetune-margin 0.1 --finetune-validate 4096 "
        "--finetune-explore 0.03")  # the kept model's command in docs/results.md, less --start and --workers


def parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    cli_train.add_arguments(p)
    return p.parse_args(["DIR", "--out", "m.pt", *argv])


def settings_of(argv: list[str]) -> TrainSettings:
    args = parse(argv)
    return st.from_arguments(args, args.recipe)


def test_the_kept_models_recipe_file_is_its_flags() -> None:
    flags = settings_of(KEPT.split())
    assert settings_of(["--recipe", str(RECIPE)]) == flags
    assert flags.dagger == DaggerSettings(rounds=22, window=3, epochs=40, lr=3e-4, focus=4)
    assert flags.finetune == TuneSettings(steps=300, batch=512, lr=3e-4, margin=0.1, validate=4096, explore=0.03)
    assert flags.fit == FitSettings() and flags.model == ModelSettings()
    assert flags.fit.epochs == 700 and flags.model.hidden == 64 and flags.finetune.explore_weight == 0.3


def test_the_hour_recipe_sets_cheap_rounds() -> None:
    s = st.load_recipe(RECIPE.with_name("hard-dagger-fast.toml"))
    assert s.dagger == DaggerSettings(rounds=8, starts=2000, successes=0.25, epochs=20, batch_size=256, window=3,
                                      finetune_steps=100)
    assert (s.fit.epochs, s.finetune.steps, s.finetune.validate) == (200, 300, 1024)
    assert s.model == ModelSettings() and s.finetune.explore == 0.0


def test_flags_override_the_recipe_and_the_rest_stands(tmp_path: Path) -> None:
    s = settings_of(["--recipe", str(RECIPE), "--dagger", "3", "--epochs", "5", "--no-distances"])
    assert (s.dagger.rounds, s.dagger.window, s.fit.epochs, s.model.distances) == (3, 3, 5, False)
    assert s.finetune.steps == 300
    assert settings_of([]) == TrainSettings()


def test_a_recipe_of_settings_reads_back_as_them(tmp_path: Path) -> None:
    s = TrainSettings(ModelSettings(hidden=16), FitSettings(keep="strict", lr=1e-2), TuneSettings(starts="dataset"))
    (tmp_path / "r.toml").write_text(st.recipe_text(s))
    assert st.load_recipe(tmp_path / "r.toml") == s
    assert st.recipe_text(s).splitlines()[:2] == ["[model]", "hidden = 16"]


@pytest.mark.parametrize(("text", "where", "message"), [
    ("[fit]\nepochs = 10\n\n[finetune]\nsteps = 3\nlearning_rate = 0.1\n", ":6:1:",
     "unknown key 'finetune.learning_rate' (the keys of [finetune]: batch, every,"),
    ("[fitting]\nepochs = 3\n", ":1:2:",
     "unknown section 'fitting' (expected one of model, fit, finetune, dagger, filter)"),
    ("[dagger]\nrounds = 2\n  focus = 0\n", ":3:3:", "dagger.focus (--dagger-focus) must be >= 1, got 0"),
    ("[fit]\nepochs = \"many\"\n", ":2:1:", "fit.epochs (--epochs) must be an integer, got 'many'"),
    ("[fit]\nkeep = \"all\"\n", ":2:1:", "fit.keep (--keep) must be one of smooth, strict, got 'all'"),
    ("[dagger]\nrounds = 2\nfocs = 3\n", ":3:1:", "select, starts, successes, window); did you mean 'focus'?"),
    ("[fit]\nepochs = \n", ":2:10: error: not valid TOML", "Invalid value"),
])
def test_a_bad_recipe_is_a_one_line_error_at_its_key(tmp_path: Path, text: str, where: str, message: str) -> None:
    path = tmp_path / "r.toml"
    path.write_text(text)
    with pytest.raises(SettingsError) as e:
        st.load_recipe(path)
    first = str(e.value).splitlines()[0]
    assert first.startswith(f"{path}{where}") and message in first, first


def test_settings_are_validated_once_where_they_are_made() -> None:
    with pytest.raises(SettingsError, match=r"^error: fit.epochs \(--epochs\) must be >= 1, got 0$"):
        FitSettings(epochs=0)
    with pytest.raises(SettingsError, match=r"finetune.lr \(--finetune-lr\) must be > 0, got 0.0"):
        TuneSettings(lr=0)
    with pytest.raises(SettingsError, match=r"fit.val_fraction \(--val-fraction\) must be in \[0, 1\), got 1.0"):
        FitSettings(val_fraction=1.0)
    with pytest.raises(SettingsError, match="must be an integer, got True"):
        ModelSettings(hidden=True)
    assert isinstance(TuneSettings(lr=1).lr, float)  # an integer where a number is asked becomes a float
    assert TrainSettings().but(fit={"epochs": 5}).fit == FitSettings(epochs=5)


def test_a_flag_per_setting_with_the_one_default() -> None:
    p = argparse.ArgumentParser()
    cli_train.add_arguments(p)
    helps = {a.option_strings[0]: a.help for a in p._actions if a.option_strings}
    for section, cls in st.SECTIONS.items():
        for f in st.fields(cls):
            flag = st.flag_of(section, f)
            assert flag in helps and f"(default {st._shown(f.default)})" in str(helps[flag]), flag
    documented = ("--epochs --seed --hidden --layers --lr --batch-size --val-fraction --keep --finetune --finetune-lr "
                  "--finetune-starts --finetune-validate --finetune-batch --finetune-margin --finetune-explore "
                  "--finetune-explore-weight --dagger --dagger-starts --dagger-epochs --dagger-lr --dagger-copies "
                  "--dagger-noise --dagger-window --dagger-focus --dagger-successes --dagger-batch-size "
                  "--dagger-finetune-steps --filter-separation --filter-slack --filter-sweeps --threads --start "
                  "--workers --executor --scheduler --restart --quiet --recipe --out").split()
    assert set(documented) <= set(helps)
    assert "700" not in inspect.getsource(cli_train) and "2000" not in inspect.getsource(cli_train)
