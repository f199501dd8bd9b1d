"""The Robotarium testbed: its scenario presets, the self-contained bundle and its verification.

Modules are imported explicitly; nothing is loaded here.
"""
