import pytest

from plans_py.reproduce.config import ConfigError, load_config
from plans_py.reproduce.stages import solve_runs


def write(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_defaults_and_solve_runs(tmp_path):
    config = load_config(write(tmp_path, '[experiment]\nname = "x"\nseeds = [1, 2]\n[infer]\nk = [5, 10]\n'))
    assert config.env == "karel" and config.filters == ("none", "static", "dynamic")
    runs = solve_runs(config)
    # Per k: one oracle run (filter none) and 2 seeds x 3 filters.
    assert len(runs) == 2 * (1 + 2 * 3)
    assert {r.name for r in runs if r.source == "oracle"} == {"oracle_k5_none", "oracle_k10_none"}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[experment]\n", "unknown table [experment]"),
        ("[solve]\nfilter = ['none']\n", "unknown key 'filter'"),
        ("[solve]\nfilters = ['sometimes']\n", "[solve] filters = ['sometimes']: expected a list drawn from"),
        ("[experiment]\nenv = 'doom'\n", "[experiment] env = 'doom'"),
        ("[infer]\nk = 0\n", "[infer] k = [0]"),
        ("[solve]\ntimeout = -1\n", "a finite number > 0"),
        ("[experiment\n", "not valid TOML"),
    ],
)
def test_bad_configs_name_table_and_key(tmp_path, text, message):
    with pytest.raises(ConfigError) as error:
        load_config(write(tmp_path, text))
    assert message in str(error.value) and "c.toml" in str(error.value)


def test_missing_config(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "none.toml")
