"""sitl_plant: stands in for the vehicle and its autopilot (physics, inner attitude loop).

It never imports ``companion``.
"""
