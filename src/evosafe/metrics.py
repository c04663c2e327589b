"""The columns of an epoch's progress.csv row that describe its rollout data: the critics'
values and how well they explain their targets (the episodes' own figures are
:class:`~evosafe.rollout.EpisodeLog`'s, the update's :func:`~evosafe.algos.ppo.update_columns`)."""

from __future__ import annotations


def explained_variance(values, returns) -> float:
    """``1 - Var(returns - values) / Var(returns)``: 1 when the critic predicts its targets, 0
    when it does no better than their mean, negative when worse; NaN when the targets do not
    vary (a cost critic before any cost was seen). Variances over the epoch's samples."""
    var = float(returns.double().var(unbiased=False))
    if var == 0.0:
        return float("nan")
    return 1.0 - float((returns.double() - values.double()).var(unbiased=False)) / var


def value_columns(data: dict, cost_names) -> dict:
    """``Value/reward``, ``Value/cost``, ``Value/Adv`` (means of the epoch's values and reward
    advantage) and ``Value/ExplainedVariance/reward``, ``.../cost`` (:func:`explained_variance`
    of each critic at rollout time); with several constraints ``Value/cost`` and the plain
    explained variance are those of their sums, and each constraint has its own column
    (``Value/cost/<name>``, ``Value/ExplainedVariance/cost/<name>``)."""
    v_c, ret_c = data["values_c"], data["ret_c"]
    several = v_c.ndim == 2
    per = v_c.mean(0).tolist() if several else []
    row = {"Value/reward": float(data["values_r"].mean()),
           "Value/cost": float(sum(per)) if several else float(v_c.mean()),
           **{f"Value/cost/{n}": v for n, v in zip(cost_names, per)},
           "Value/Adv": float(data["adv_r"].mean()),
           "Value/ExplainedVariance/reward": explained_variance(data["values_r"], data["ret_r"]),
           "Value/ExplainedVariance/cost": explained_variance(v_c.sum(1), ret_c.sum(1)) if several
           else explained_variance(v_c, ret_c)}
    if several:
        row.update({f"Value/ExplainedVariance/cost/{n}": explained_variance(v_c[:, j], ret_c[:, j])
                    for j, n in enumerate(cost_names)})
    return row
