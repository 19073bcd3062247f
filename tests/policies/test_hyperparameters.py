"""A hyperparameter dataclass becomes command-line flags, with its field docstrings as help."""

from __future__ import annotations

import argparse

import pytest

from policies.learn.hyperparameters import add_arguments, field_docs, from_arguments
from policies.learn.qlearning import QLearningConfig


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="t")
    add_arguments(p, QLearningConfig)
    return p


def test_flags_override_only_what_is_given():
    args = parser().parse_args(["--lr", "0.2", "--lr-schedule", "visits", "--gamma", "0.5", "--envs", "8"])
    config = from_arguments(QLearningConfig, args)
    assert config == QLearningConfig(lr=0.2, lr_schedule="visits", gamma=0.5, envs=8)
    assert from_arguments(QLearningConfig, parser().parse_args([])) == QLearningConfig()


def test_literal_fields_become_choices(capsys):
    with pytest.raises(SystemExit) as info:
        parser().parse_args(["--lr-schedule", "sometimes"])
    assert info.value.code == 2
    assert "invalid choice: 'sometimes'" in capsys.readouterr().err


def test_help_shows_the_field_docstrings():
    text = " ".join(parser().format_help().split())
    assert field_docs(QLearningConfig)["epsilon_decay"] in text
    assert "(default: 0.1)" in text
