"""The teaching experiment's learning options: the paper's parameters by default, any of them
changed from the command line, and a clear error for a value out of range."""

from __future__ import annotations

from pathlib import Path

import pytest

from core.experiments import teach
from core.experiments.teach_draws import unlike_the_paper
from core.views.td import TDParams


def _params(*argv: str) -> TDParams:
    """The learning parameters ``pavlov experiment teach`` would use for ``argv``."""
    return teach.learning_params(teach.parser().parse_args([*argv, "--out", "unused"]))


def test_the_defaults_are_the_papers() -> None:
    assert _params() == TDParams()
    assert TDParams() == TDParams(alpha=0.9, gamma=0.9, epsilon=0.99, decay=0.95, epochs=50,
                                  steps=100)  # fmt: skip


def test_each_parameter_can_be_set() -> None:
    got = _params("--alpha", "0.5", "--gamma", "0", "--epsilon", "1", "--decay", "0.975",
                  "--epochs", "100", "--steps", "20")  # fmt: skip
    assert got == TDParams(alpha=0.5, gamma=0.0, epsilon=1.0, decay=0.975, epochs=100, steps=20)


def test_quick_means_10_epochs_unless_told() -> None:
    assert _params("--quick") == TDParams(epochs=10)
    assert _params("--quick", "--epochs", "3") == TDParams(epochs=3)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--alpha", "0"], "argument --alpha: must be above 0 and at most 1, got 0"),
        (["--alpha", "1.5"], "argument --alpha: must be above 0 and at most 1, got 1.5"),
        (["--gamma", "-0.1"], "argument --gamma: must be from 0 to 1, got -0.1"),
        (["--epsilon", "nan"], "argument --epsilon: must be a number, got 'nan'"),
        (["--decay", "fast"], "argument --decay: must be a number, got 'fast'"),
        (["--epochs", "0"], "argument --epochs: must be at least 1, got 0"),
        (["--steps", "2.5"], "argument --steps: must be a whole number, got '2.5'"),
    ],
)
def test_a_value_out_of_range_is_refused(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        teach.main([*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_the_report_names_the_parameters_that_are_not_the_papers() -> None:
    assert unlike_the_paper(TDParams().__dict__) == ""
    assert unlike_the_paper(TDParams(epochs=100, decay=0.975).__dict__) == (
        ", learning: decay=0.975, epochs=100"
    )


def test_every_areas_choice_learns_on_a_variant_of_what_the_areas_allow(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from core.experiments.teach_areas import VARIANTS

    assert set(teach.AREAS.values()) <= set(VARIANTS)
    for choice in teach.AREAS:
        assert teach.parser().parse_args(["--areas", choice, "--out", "x"]).areas == choice
    with pytest.raises(SystemExit) as exc:
        teach.main(["--areas", "walls", "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert "argument --areas: invalid choice: 'walls'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
