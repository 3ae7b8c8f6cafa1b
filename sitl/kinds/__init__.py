"""The emulator's vehicle kinds, one package each; sitl/kinds/registry.py lists them.

This file imports nothing: a kind's modules build on sitl.autopilot's modes and types, and the
generic autopilot builds on the registry, so the registry is imported where it is used.
"""
