"""What the study trains in each set-up: the paper's set-up's learner and its settings."""

from __future__ import annotations

import pytest

from spinback.experiments.reproduce import (
    PAPER_SETUP_PHYSICS,
    PAPER_SETUP_PLANNER,
    StudyConfig,
    _paper_train_config,
    _shares_episodes,
    paper_setup_train_config,
)
from spinback.learning.config import TrainConfig


def test_spinbacks_learner_in_the_papers_setup_plans_drag_free_with_a_free_correction() -> None:
    config = _paper_train_config(StudyConfig(groups=("300-0-0-0",)), "300-0-0-0", 4)
    spinback = StudyConfig(groups=("300-0-0-0",)).train_config("300-0-0-0", 4)
    assert config.encoder == "physics" and config.planner == PAPER_SETUP_PLANNER == "parabolic"
    assert (config.actor_prior_weight, config.residual_floor) == (0.0, 100.0)
    assert config.seed == 4 and config.group == "300-0-0-0"
    # Nothing else differs from spinback's set-up's learner of the same group and seed.
    changed = {k for k, v in config.to_dict().items() if spinback.to_dict()[k] != v}
    assert changed == {"planner", *PAPER_SETUP_PHYSICS}


def test_the_papers_own_learner_is_one_setting_away() -> None:
    study = StudyConfig(groups=("100-1-1-3",), paper_setup_encoder="paper")
    config = _paper_train_config(study, "100-1-1-3")
    paper = TrainConfig.paper(group="100-1-1-3")
    assert config.encoder == "paper" and config.planner == "parabolic"
    assert config.to_dict() == {**paper.to_dict(), "planner": "parabolic"}


def test_the_studys_overrides_win_over_the_papers_setup_settings() -> None:
    study = StudyConfig(groups=("100-0-0-0",), train_overrides={"residual_floor": 30.0})
    config = _paper_train_config(study, "100-0-0-0")
    assert config.residual_floor == 30.0 and config.actor_prior_weight == 0.0
    base = TrainConfig(residual_floor=30.0)
    assert paper_setup_train_config(base).residual_floor == 100.0
    assert paper_setup_train_config(base, {"residual_floor": 30.0}).residual_floor == 30.0


@pytest.mark.parametrize("encoder", ["Paper", "lstm", 1, None])
def test_a_bad_paper_setup_encoder_is_named(encoder) -> None:
    with pytest.raises(ValueError, match=f"paper_setup_encoder.*{encoder!r}"):
        StudyConfig(paper_setup_encoder=encoder)


def test_only_spinbacks_learner_shares_the_first_runs_encoder_and_episodes() -> None:
    for encoder, shares in (("physics", True), ("paper", False)):
        study = StudyConfig(groups=("300-2-2-5",), paper_setup_encoder=encoder)
        base = study.train_config("300-2-2-5", 1)
        assert _shares_episodes(base, _paper_train_config(study, "300-2-2-5", 1)) is shares
    other_seed = _paper_train_config(StudyConfig(groups=("300-2-2-5",)), "300-2-2-5", 2)
    assert not _shares_episodes(base, other_seed)
