"""The simulated scene and its sensors: every part of fusewatch runs and is tested against it.

The scene is a pure function of (seed, scenario, time), so independent driver processes agree on
where everyone is without talking to each other; the supervisor gives them a common time zero.
"""
