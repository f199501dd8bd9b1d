"""The model of the paper: geometry, spill world, sensing, controllers, safety filters, configs.

Nothing here knows the ``rps`` API: the mission layer reads the robots' facts from it and hands
them in. Modules are imported explicitly; nothing is loaded here.
"""
