import pytest

from pyramid.core.config import DEFAULT, PAPER, PyramidConfig, parse_config


def test_named_configs_parse():
    assert parse_config("paper") == PAPER
    assert parse_config("default") == DEFAULT
    assert PAPER.placement == "centre" and PAPER.storage == "u8" and PAPER.metric == "P3" and PAPER.stencil == 8


def test_spec_applies_changes_on_a_base():
    cfg = parse_config("paper,metric=P5,stencil=12,footprint=true")
    assert (cfg.metric, cfg.stencil, cfg.footprint, cfg.storage) == ("P5", 12, True, "u8")
    assert parse_config("start=8").start == 8  # on top of default
    assert parse_config("area_power=0.5").area_power == 0.5


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT, PAPER.replace(metric="contrast", supersample=2)])
def test_spec_round_trips(cfg):
    assert parse_config(cfg.spec()) == cfg


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ("metric=P4", "metric must be one of"),
        ("stencil=9", "stencil must be one of"),
        ("bogus=1", "bad config entry"),
        ("start=x", "takes a number"),
        ("nosuch", "unknown configuration"),
        ("footprint=true", "centre"),
        ("", "empty"),
    ],
)
def test_bad_specs_say_what_is_wrong(spec, words):
    with pytest.raises(ValueError, match=words):
        parse_config(spec)


def test_levels_count():
    assert PyramidConfig(start=4).levels == 3
    assert PyramidConfig(start=16, supersample=2).levels == 7
    assert PyramidConfig(start=1).levels == 1
