"""docs/rewards.md's tables rendered from the reward table: each row's weight and parameters at their defaults,
and its function's docstring as the measure."""

from __future__ import annotations

from hiwalk.train.reward_table import REWARD_TABLE, term_function
from hiwalk.train.reward_terms import Term
from hiwalk.train.rewards_config import RewardsConfig


def table_rows(paper: bool) -> list[str]:
    """docs/rewards.md's rows of REWARD_TABLE's locomotion terms (term, measure, weight, parameters) or of the
    paper's (term, weight, literal form, intent form, parameters), from the declarations and the functions'
    docstrings, the parameters at their defaults."""
    defaults = RewardsConfig()
    rows = []
    for term in REWARD_TABLE:
        if term.paper != paper:
            continue
        params = ", ".join(f"{name} = {_markdown(getattr(defaults, name))}" for name in term.params)
        if paper:
            forms = (_measure(term_function(term.name, form)) for form in ("literal", "intent"))
            rows.append(f"| {term.name} | {term.weight:g} | {' | '.join(forms)} | {params} |")
        else:
            rows.append(f"| {term.name} | {_measure(term_function(term.name, 'intent'))} | {term.weight:g} | "
                        f"{params} |")
    return rows


def _measure(function: Term) -> str:
    return _markdown(" ".join((function.__doc__ or "").split()))


def _markdown(value: object) -> str:
    if isinstance(value, tuple):
        return f"[{', '.join(_markdown(item) for item in value)}]"
    return str(value).replace("|", "\\|")
