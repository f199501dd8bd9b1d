"""The coverage mission over the ``rps`` API: one loop step in named phases, and its set-up.

Modules are imported explicitly; nothing is loaded here.
"""
