"""Other simulators and frameworks: MuJoCo (model in and out, an engine) and Gymnasium.

``import dipcontrol.interop.gym`` registers ``dipcontrol/DoublePendulumCart-v0``.
"""
