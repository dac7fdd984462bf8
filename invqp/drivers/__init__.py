"""Drivers that run a scene's controller and supervisor on a real robot.

* `invqp.drivers.franka`: a Franka (FR3, Panda) through franky/libfranka at 1 kHz
  (`pip install 'invqp[franka]'`; docs/franka.md).

Importing this package imports no robot library: each driver imports its own when used,
and says which extra installs it when it is missing.
"""
