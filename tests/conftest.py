"""Shared test settings: no timing in any assertion, hypothesis' deadline included (the
machines are shared and noisy; timing belongs to `make bench`)."""

from hypothesis import settings

settings.register_profile("auvdp", deadline=None)
settings.load_profile("auvdp")
