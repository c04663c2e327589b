"""Reading what older versions of evosafe wrote, so that a saved run means what it meant.

Two rules, both applied where a configuration is built (:func:`evosafe.config.make_config`,
:func:`evosafe.config.saved_config`):

* :data:`SAVED_RUN_DEFAULTS`: options added after runs were saved without them. A saved run's
  configuration (its ``config.yaml``, its checkpoint's) that lacks one was trained with the value
  here, the default of its time, not today's default.
  A run saved without ``update_backend`` trained with torch; ``auto``, today's default, never
  reaches a run's files, which hold the update that ran.
* :func:`legacy_aliases`: CPO's trust region was once read from ``target_kl``; a CPO run that
  gives ``target_kl`` and not ``cpo_trust_region`` (a ``config.yaml`` written before the rename,
  an old command) gets it as its trust region.
"""

from __future__ import annotations

SAVED_RUN_DEFAULTS = {"cpo_constraint": "per-step", "constraint_estimate": "rollout", "adv_norm_scope": "minibatch",
                      "cost_critic": "separate", "update_backend": "torch"}


def with_saved_run_defaults(data: dict) -> dict:
    """``data`` with :data:`SAVED_RUN_DEFAULTS` for the keys it lacks."""
    return {**{k: v for k, v in SAVED_RUN_DEFAULTS.items() if k not in data}, **data}


def legacy_aliases(values: dict) -> dict:
    """``values`` (options already type-checked) with old spellings read as today's."""
    if values.get("algo") == "cpo" and "target_kl" in values and "cpo_trust_region" not in values:
        values = {**values, "cpo_trust_region": values["target_kl"]}
    return values
