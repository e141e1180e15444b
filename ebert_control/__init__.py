"""eBert quadruped stack."""
