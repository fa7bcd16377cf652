"""Shipped campaign plans (package data): ``default.toml``."""
