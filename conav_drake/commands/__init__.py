"""The `conav` subcommands (one module each) and what their options share."""

# Written out rather than built from world.policies.SCRIPTED_POLICIES and policy.runner.SHIPPED_MODELS,
# whose imports would cost every `conav` call about 0.5 s; a test keeps it complete.
POLICY_HELP = ("a scripted policy (straight, orca, patient_follow, path_follow, guide, local_guide), "
               "a shipped model (v1, v2, dsrnn, v1_deploy, v1_offset) or a .safetensors checkpoint")


def optional_yes(value: str | None) -> bool | None:
    """A `--flag {yes,no}` option that overrides a config only when given: True, False or None."""
    return None if value is None else value == "yes"
