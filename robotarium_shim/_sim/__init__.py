"""The shim's own machinery: what the testbed's ``rps`` package does not have.

``settings`` (ShimSettings from environment variables / overrides), ``arena`` (arena profiles),
``errors`` (the Robotarium's exceptions and per-step counts), ``verdict`` (``debug()``'s
report), ``sensor_model`` (distance sensors, encoders, IMU in pure numpy), ``hardware`` (the
GRITSbot hardware model), ``startup_drive`` / ``startup`` (the testbed's start-up drive),
``figure`` (drawing), ``barrier_qp`` / ``barrier_osqp`` / ``certificates`` (behind
``utilities.barrier_certificates``), ``deprecation`` (the v1 names), ``alias`` / ``surface``
(``import rps...`` and the strict facades) and ``runner`` (``python -m robotarium_shim``).
Scripts written for the testbed never import it; rps-pivot's local tools do.
"""
