"""The command lines of can_policy: ``train`` and ``evaluate``."""
