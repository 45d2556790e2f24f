"""Evaluation: gait and robustness metrics, and the `hiwalk-eval` suite that measures a policy with them."""
